# SPDX-License-Identifier: BSD-3-Clause
# The Python module `kdereg` (pybind11 from Debian's pybind11-dev, numpy at run time): one compiled
# extension that converts numpy arrays, calls kdereg::core and converts back. Built for the
# interpreter Python3_EXECUTABLE names (Debian's /usr/bin/python3 when it exists), installed into
# KDEREG_PYTHON_INSTALL_DIR (Debian's dist-packages layout, so the .deb puts it where that
# interpreter looks).

# NO_EXTRAS: no link-time optimisation (the module only converts; the work is in kdereg_core, which
# is not LTO-compiled) -- it made every link a minute of serial LTO on 2 cores.
pybind11_add_module(kdereg_python MODULE NO_EXTRAS kdereg_module.cpp bind_estimate.cpp convert.cpp)
set_target_properties(kdereg_python PROPERTIES OUTPUT_NAME kdereg
                      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/site)
target_link_libraries(kdereg_python PRIVATE kdereg::core)
kdereg_set_warnings(kdereg_python)
install(TARGETS kdereg_python LIBRARY DESTINATION ${KDEREG_PYTHON_INSTALL_DIR})

# The pytest suite on the build tree (scripts/test.sh runs it again on the installed tree and on
# the unpacked .deb).
if(KDEREG_BUILD_TESTS)
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import pytest, numpy"
                  RESULT_VARIABLE _kdereg_pytest_missing OUTPUT_QUIET ERROR_QUIET)
  if(_kdereg_pytest_missing EQUAL 0)
    set(_kdereg_py_env "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}/site"
                       "KDEREG_DATA_DIR=${PROJECT_SOURCE_DIR}/data")
    if(TARGET kdereg_handeye)
      list(APPEND _kdereg_py_env "KDEREG_HANDEYE=$<TARGET_FILE:kdereg_handeye>")
    endif()
    add_test(NAME python.pytest
             COMMAND ${CMAKE_COMMAND} -E env ${_kdereg_py_env}
                     ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider
                     ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  else()
    message(STATUS "kdereg: pytest or numpy missing for ${Python3_EXECUTABLE}; python.pytest not added")
  endif()
endif()
