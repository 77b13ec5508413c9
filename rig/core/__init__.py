"""The floor every other rig package stands on: nothing here imports another rig package but
:mod:`rig.errors`, and nothing heavy is imported at package level.

* :mod:`rig.core.corners`: corner, axle and side names;
* :mod:`rig.core.registry`: :class:`~rig.core.registry.Registry`, the one table type for plural things
  (model elements, effects, excitation signals, import formats, manoeuvres, differentials);
* :mod:`rig.core.schema`: the declarative YAML mapping checker (one-line errors naming file and key);
* :mod:`rig.core.protocol`: the bus protocol of the rig DBC: node states, control commands, the
  role-to-signal table;
* :mod:`rig.core.rigspec`: the rig hardware (actuators, safety timing) and the rig file;
* :mod:`rig.core.sensors`: the sensor chain (model outputs to roles, latency, gain, noise);
* :mod:`rig.core.iso8608`: the ISO 8608 road classes (displacement PSD levels);
* :mod:`rig.core.pacing`: the absolute-deadline loop; :mod:`rig.core.batch`: one socket write per step;
* :mod:`rig.core.procs`: stopping child processes and the stop flag of a process's own loop;
* :mod:`rig.core.results`: the JSON of typed results (``to_json()``, :func:`~rig.core.results.jsonable`).
"""
