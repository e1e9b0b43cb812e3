# Script mode (cmake -P): turns one OpenCL C file (or another embedded text file, such as the viewer's
# page) into a C++ raw-string include.
# Inputs: IN (the .cl or shared .h file), OUT (the .inc to write). The delimiter is chosen so that no
# kernel text can close the raw string early; the build fails loudly if a file ever contains it.
file(READ "${IN}" text)
string(FIND "${text}" ")nerfcl_cl\"" clash)
if(NOT clash EQUAL -1)
  message(FATAL_ERROR "${IN} contains the raw-string delimiter )nerfcl_cl\"")
endif()
file(WRITE "${OUT}.tmp" "R\"nerfcl_cl(${text})nerfcl_cl\"\n")
file(RENAME "${OUT}.tmp" "${OUT}")
