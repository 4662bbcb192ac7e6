# The comparator of pd_feedforward.py (its module on PYTHONPATH).
defaults:
  - override /approximator@_global_.approximator: none
kind: pd_feedforward
_target_: pd_feedforward.PDFeedforward
