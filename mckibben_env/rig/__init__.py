"""From the simulator to a rig and back: export a controller, run it over a serial line, and a
simulated rig behind a pseudo-terminal that speaks the same protocol (docs/RIG.md).

- :mod:`~mckibben_env.rig.export`: a trained policy or a PID file to one JSON artefact, loaded
  into the Rust ``Controller``;
- :mod:`~mckibben_env.rig.protocol`: the line protocol (commands out, readings in);
- :mod:`~mckibben_env.rig.loop`: ``mckibben run``, the control loop and its watchdog;
- :mod:`~mckibben_env.rig.simrig`: ``mckibben sim-rig``, the simulator behind a pty;
- :mod:`~mckibben_env.rig.commands`: the CLI commands.
"""
