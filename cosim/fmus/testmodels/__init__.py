"""The project's own small test FMUs (FMI 2.0 and 3.0, model exchange and co-simulation),
built from C99 sources with the system C compiler: see :mod:`cosim.fmus.testmodels.build`."""
