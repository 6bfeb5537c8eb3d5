"""Bags, CDR encoders and decoders, the CSV table, what Foxglove and RViz draw."""
