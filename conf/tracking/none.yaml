defaults:
  - /schema/tracking_none@_here_
  - _self_

backend: none
