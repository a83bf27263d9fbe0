"""Field data: ``importer`` (a logger's CSV to a field bag), ``player`` (the ``field_player`` node
that publishes a field bag's commands), ``replay`` (the twin driven by field commands, compared with
the field measurements), ``align`` (the logger clock's offset), ``calibrate`` (least squares on the
replay errors), ``generate`` (a logger CSV made by a twin run)."""
