"""Patch and volume names, defined once for gmsh, OpenFOAM and the readers."""

INLET = "inlet"
OUTLET = "outlet"
WALLS = "walls"
FRONT_AND_BACK = "frontAndBack"
FLUID = "fluid"

PATCHES = (INLET, OUTLET, WALLS, FRONT_AND_BACK)
