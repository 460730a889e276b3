"""Identification of a robot's dynamic parameters from recorded joint data.

``servogen excite`` designs an excitation trajectory (:mod:`.excitation`, a Fourier
series of :mod:`.fourier`); ``servogen identify`` reads recorded data (:mod:`.data`),
stacks the regressor (:mod:`.regressor`), solves by least squares or a semidefinite
program over physically consistent standard parameters (:mod:`.solve`,
:mod:`.standard`), checks the result (:mod:`.consistency`) and writes it
(:mod:`.report`). See docs/identification.md.
"""

from servogen.identify.fourier import FourierReference, fourier_reference, read_reference

__all__ = ["FourierReference", "fourier_reference", "read_reference"]
