"""PX4 itself: ``sitl`` (start and stop PX4 SITL, isolation), ``hil`` (the ``flightstack hil``
bring-up), ``params`` (the x500 told to PX4), ``sensors`` (the sensor settings)."""
