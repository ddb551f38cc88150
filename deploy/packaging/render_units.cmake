# Renders the systemd unit templates deploy/systemd/*.in into AB_UNIT_OUT_DIR with the paths of
# one install filled in. Used at install time (deploy/packaging/install_time.cmake) and by
# tests/deploy/systemd_units_test.sh (cmake -P, with the build's binaries), so what the test
# verifies is what an install writes. Inputs (absolute paths):
#   AB_SOURCE_DIR    the source tree
#   AB_UNIT_OUT_DIR  where the rendered units go
#   ALICEBENCH_UNIT_BINDIR, ALICEBENCH_UNIT_SYSCONFDIR, ALICEBENCH_UNIT_DOCDIR
# Sets AB_RENDERED_UNITS to the rendered files (include()d, so in the includer's scope).
foreach(_ab_var AB_SOURCE_DIR AB_UNIT_OUT_DIR ALICEBENCH_UNIT_BINDIR ALICEBENCH_UNIT_SYSCONFDIR
        ALICEBENCH_UNIT_DOCDIR)
  if(NOT IS_ABSOLUTE "${${_ab_var}}")
    message(FATAL_ERROR "render_units.cmake: ${_ab_var} must be an absolute path, got '${${_ab_var}}'")
  endif()
endforeach()
file(GLOB _ab_templates "${AB_SOURCE_DIR}/deploy/systemd/*.in")
if(NOT _ab_templates)
  message(FATAL_ERROR "render_units.cmake: no unit templates in ${AB_SOURCE_DIR}/deploy/systemd")
endif()
set(AB_RENDERED_UNITS "")
foreach(_ab_template IN LISTS _ab_templates)
  get_filename_component(_ab_name "${_ab_template}" NAME)
  string(REGEX REPLACE "\\.in$" "" _ab_name "${_ab_name}")
  configure_file("${_ab_template}" "${AB_UNIT_OUT_DIR}/${_ab_name}" @ONLY)
  list(APPEND AB_RENDERED_UNITS "${AB_UNIT_OUT_DIR}/${_ab_name}")
endforeach()
