"""Sub-commands of the ``wdpss-opt`` command line, one module each (see :mod:`wdpss_opt.cli`)."""
