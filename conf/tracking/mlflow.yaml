# MLflow tracking on a local SQLite store (MLflow 3 refuses the ./mlruns file store by default).
# Paths are relative to the working directory; view with `mlflow ui --backend-store-uri sqlite:///mlflow.db`.
defaults:
  - /schema/tracking_mlflow@_here_
  - _self_

backend: mlflow
uri: sqlite:///${oc.env:FINGAN_MLFLOW_DB,mlflow.db}
artifact_location: ${oc.env:FINGAN_MLFLOW_ARTIFACTS,mlartifacts}
experiment: fingan
