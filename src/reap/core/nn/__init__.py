"""Network parts that more than one chapter uses."""
