"""The standalone C controller (``servogen export-controller``): :mod:`~servogen.deploy.generator`
writes the folder from a scenario, :mod:`~servogen.deploy.build` builds and runs it with its
Makefile; ``templates/`` holds the C, Make, CMake and README templates."""
