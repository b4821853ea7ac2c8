"""The command-line programs: each a thin layer (options, files, messages) over the library
function a Python user calls the same way. odin.cli registers them."""
