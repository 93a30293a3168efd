"""Tables, figures and the report: everything computed from finished evaluations and traces.

Kept apart from training and evaluation so that restyling a table or a plot reruns nothing
expensive.
"""
