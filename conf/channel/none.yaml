# No communication: receivers get zeros (the lower bound). Self-loops still carry a node's own value.
defaults:
  - none_schema
  - _self_
name: none
