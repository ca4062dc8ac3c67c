"""The exposure-time model of the CGI for calibrator visits (pure: no database).

:mod:`~polstd.exposure.instrument` holds the carried numbers (cgi-eetc's curves and EXCAM constants),
:mod:`~polstd.exposure.detector` the EMCCD noise and the frame-setting search,
:mod:`~polstd.exposure.calculator` a star's count rates and the visit's exposure.
"""
