"""delibctl: learn which way to think — deliberative coordination for a goalie robot.

An implementation of Ulam, "The Coordination of Deliberative Reasoning in a Mobile Robot":
a goalie picks, every 200 ms, one of three ball predictors and a time budget from learned
process profiles Q(class, process, budget).
"""

__version__ = "0.1.0"
