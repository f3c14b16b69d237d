"""Files: netCDF/CSV writing and reading, atomic writes and provenance attributes
(:mod:`.netcdf`), and the dataset of a run built from its records (:mod:`.dataset`).
"""
