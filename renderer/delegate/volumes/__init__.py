"""UsdVol volumes to core volumes: shader.py (the TesseraVolume shader), fields.py
(OpenVDBAsset fields, sequences, loading), blackbody.py (the emission table),
adapter.py (Volume prims and their updates)."""
