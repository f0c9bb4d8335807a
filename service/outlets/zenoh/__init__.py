"""The zenoh outlet: mavkin's estimates on a zenoh network (DESIGN.md key space), and
the consumer that feeds a dashboard from it (``mavkin run zenoh``)."""
