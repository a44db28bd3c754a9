"""The object catalogue, built procedurally: shapes, five families of designs, the build into assets/, a sheet."""
