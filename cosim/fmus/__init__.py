"""The project's FMUs: building them (:mod:`cosim.fmus.build`), their model descriptions, the
pythonfmu adapter; the C99 core of the models they are made of lives in the source folder
``fmus/`` of a checkout (``cosim/fmus/`` beside these modules in a wheel; found by
:func:`cosim._csources.c_root`).

The C sources: one folder per model (``bldc_motor/``, ``multirotor_body/``, ``controller/``,
``crane/``, ``trajectory/``; shared ``common/``), each with its model code, its variable table
and its FMU description (``fmu.c``); one FMI 2.0 co-simulation layer for all of them
(``fmi2/``). ``pip install`` compiles the core into ``cosim._core`` (the Python bindings in
``cosim/models``) and the FMU binaries into ``_prebuilt/`` of that folder.

Kinds: ``trajectory``, ``bldc_motor``, ``multirotor_body``, ``controller``, ``crane`` (native),
``jsbsim_body`` (pythonfmu, around JSBSim's Python module).
``cosim.fmus.build.ensure_built(out_dir)`` builds missing or stale FMUs and returns ``{kind:
path}``; ``cosim.fmi.FmuInstance`` runs one instance through fmpy by variable name. See
docs/fmus.md.
"""
