# null tracking_uri: the embedded SQLite store sqlite:///<runs>/mlflow.db, artifacts under runs/.
tracking_uri: null
experiment: null            # null: one experiment per track
log_models: false           # true: also log the final policy as an MLflow pytorch model
