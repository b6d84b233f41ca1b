"""The slave side of rths: the supervisor runtime (``runtime``) and the site-loop factory
(``site_loops``) over rths_slave_actuator/ and rths_slave_table/. Never imports rths_master."""
