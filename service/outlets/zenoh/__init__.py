"""The zenoh outlet: mavkin's estimates on a zenoh network (the key space of docs/api.md), and
the consumer that feeds a dashboard from it (``mavkin run zenoh``)."""
