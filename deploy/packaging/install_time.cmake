# The install-time half of the install rules (deploy/packaging/packaging.cmake): the files whose
# content or place depends on the prefix an install really uses, `cmake --install --prefix P`
# or /usr when CPack stages the Debian package, which is known only now, not at configure time.
# Run by install(CODE), which sets (GNUInstallDirs' values, relative or absolute):
#   AB_SOURCE_DIR, AB_BINARY_DIR, AB_BINDIR, AB_SYSCONFDIR, AB_DOCDIR
# Files go through file(INSTALL), which adds $ENV{DESTDIR} and records them in the manifest.
set(_ab_prefix "${CMAKE_INSTALL_PREFIX}")
macro(_ab_full out dir)
  if(IS_ABSOLUTE "${dir}")
    set(${out} "${dir}")
  else()
    set(${out} "${_ab_prefix}/${dir}")
  endif()
endmacro()
_ab_full(ALICEBENCH_UNIT_BINDIR "${AB_BINDIR}")
_ab_full(ALICEBENCH_UNIT_DOCDIR "${AB_DOCDIR}")
# The sysconfdir where GNUInstallDirs puts it: /etc for the prefixes / and /usr, /etc/opt/X for
# /opt/X, else <prefix>/etc.
if(IS_ABSOLUTE "${AB_SYSCONFDIR}")
  set(ALICEBENCH_UNIT_SYSCONFDIR "${AB_SYSCONFDIR}")
elseif(_ab_prefix MATCHES "^/(usr/?)?$")
  set(ALICEBENCH_UNIT_SYSCONFDIR "/etc")
elseif(_ab_prefix MATCHES "^/opt/")
  set(ALICEBENCH_UNIT_SYSCONFDIR "/etc${_ab_prefix}")
else()
  set(ALICEBENCH_UNIT_SYSCONFDIR "${_ab_prefix}/${AB_SYSCONFDIR}")
endif()

# The systemd units, with this install's bindir, sysconfdir and docdir in them. systemd reads
# /usr/lib/systemd/system (the package) and /usr/local/lib/systemd/system (the default prefix);
# for any other prefix, link them into /etc/systemd/system (docs/deploy.md).
set(AB_UNIT_OUT_DIR "${AB_BINARY_DIR}/install-units")
include("${AB_SOURCE_DIR}/deploy/packaging/render_units.cmake")
file(INSTALL ${AB_RENDERED_UNITS} DESTINATION "${_ab_prefix}/lib/systemd/system"
     FILE_PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ)

# The server's config, where the unit reads it. An existing one (edited, or from an earlier
# install) is kept; the example is also installed under the docdir. In the Debian package this
# file is a conffile, so dpkg keeps an edited copy on upgrade and asks about a changed example.
set(_ab_config "${ALICEBENCH_UNIT_SYSCONFDIR}/alicebench/server.toml")
if(EXISTS "$ENV{DESTDIR}${_ab_config}")
  message(STATUS "Keeping: $ENV{DESTDIR}${_ab_config} (an existing config is never replaced; "
                 "the example is ${ALICEBENCH_UNIT_DOCDIR}/examples/server.example.toml)")
else()
  file(INSTALL "${AB_SOURCE_DIR}/deploy/server.example.toml"
       DESTINATION "${ALICEBENCH_UNIT_SYSCONFDIR}/alicebench" RENAME server.toml
       FILE_PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ)
endif()
