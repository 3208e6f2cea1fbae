"""The sub-commands of ``flightstack`` (one module each; see ``flightstack.cli``)."""
