# Finds pybind11 (Debian: pybind11-dev) for the Python module, with an interpreter that has numpy.
# Sets SLIDEMAP_PYBIND11_FOUND. Quiet when pybind11 is missing: the rest of the build does not need it.
#
# The interpreter: Python3_EXECUTABLE when given; otherwise the first `python3` on the PATH that can
# import numpy, else /usr/bin/python3 (Debian's, where python3-numpy and python3-pytest install): a
# PATH that starts with a version manager's python3 without numpy would otherwise build a module that
# its own tests cannot import.
set(SLIDEMAP_PYBIND11_FOUND OFF)
if(NOT Python3_EXECUTABLE)
  find_program(SLIDEMAP_PATH_PYTHON3 NAMES python3 NO_CACHE)
  foreach(candidate ${SLIDEMAP_PATH_PYTHON3} /usr/bin/python3)
    if(EXISTS "${candidate}")
      execute_process(COMMAND "${candidate}" -c "import numpy" RESULT_VARIABLE has_numpy OUTPUT_QUIET ERROR_QUIET)
      if(has_numpy EQUAL 0)
        set(Python3_EXECUTABLE "${candidate}" CACHE FILEPATH "Python interpreter of the slidemap module")
        break()
      endif()
    endif()
  endforeach()
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
if(Python3_FOUND)
  set(PYBIND11_FINDPYTHON ON)
  set(Python_EXECUTABLE "${Python3_EXECUTABLE}")
  find_package(pybind11 2.10 CONFIG QUIET)
  if(pybind11_FOUND)
    set(SLIDEMAP_PYBIND11_FOUND ON)
  endif()
endif()
