"""The member daemon and its edges: settings, the control client, CurveZMQ and keys, fault
injection, metrics, logs."""
