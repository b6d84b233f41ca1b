"""Ground motion: a record, read from its file or found by name, processed into consistent
ground kinematics for a run, and checked. One module per job (import from it):

* ``record.py``: ``GroundMotion`` (a uniformly sampled record, m/s²) and the record errors;
* ``readers.py``: the file formats (PEER AT2, JMA text/CSV, two-column, MATLAB) and
  ``read_record``;
* ``named.py``: the built-in El Centro and the search by name (``load_record``,
  ``find_record_file``, ``$RTHS_RECORDS``);
* ``kinematics.py``: ``GroundKinematics`` (a, v, d on one time base) and the trapezoidal
  integration;
* ``processing.py``: the ``baseline`` / ``legacy`` / ``none`` processings and
  ``ground_kinematics``;
* ``checks.py``: ``check_processed`` (the processed input is still the record).

File reading happens only in ``readers.py`` and ``named.py``; the rest is pure numerics.
"""
