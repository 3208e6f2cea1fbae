"""The C99 core of the project's models and their native FMI 2.0 co-simulation FMUs.

One folder per model (``bldc_motor/``, ``multirotor_body/``, ``controller/``, ``crane/``,
``trajectory/``; shared ``common/``), each with its model code, its variable table and its FMU
description (``fmu.c``); one FMI 2.0 co-simulation layer for all of them (``fmi2/``). ``pip
install`` compiles the core into ``cosim._core`` (the Python bindings in ``cosim/models``) and
the FMU binaries into ``fmus/_prebuilt/``.

Kinds: ``trajectory``, ``bldc_motor``, ``multirotor_body``, ``controller``, ``crane`` (native),
``jsbsim_body`` (pythonfmu, around JSBSim's Python module). ``fmus.build.ensure_built(out_dir)``
builds missing or stale FMUs and returns ``{kind: path}``; ``cosim.fmi.FmuInstance`` runs
one instance through fmpy by variable name. See docs/fmus.md.
"""
