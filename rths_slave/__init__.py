"""The slave side of rths: the supervisor runtime (``runtime``), the one servo loop
(``servo``) against a ``Plant`` (``plant``), the site-kind registry (``kinds``) over
rths_slave_actuator/ and rths_slave_table/ (what is specific to each kind), and the site-loop
factory (``site_loops``). Never imports rths_master."""
