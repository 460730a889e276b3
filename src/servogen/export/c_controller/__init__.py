"""The standalone C controller (``servogen export-controller``): ``generator`` writes the
folder from a scenario, ``build`` builds and runs it with its Makefile, ``cli`` is the
sub-command; ``templates/`` holds the C, Make, CMake and README templates."""
