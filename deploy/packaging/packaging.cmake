# Install rules beyond the binaries (their install(TARGETS) are in server/ and client/), and the
# Debian package: `cpack -G DEB` in build/release gives alicebench_<version>_<arch>.deb
# (docs/deploy.md). Included from the top-level CMakeLists.txt after GNUInstallDirs.
#
# Installed: bin/alicebench-server, bin/alicebench; lib/systemd/system/ the units of
# deploy/systemd/ (rendered at install time, deploy/packaging/install_time.cmake); the config
# <sysconfdir>/alicebench/server.toml (never over an existing one); share/doc/alicebench/ the
# README, docs/*.md and examples/server.example.toml.

install(FILES ${PROJECT_SOURCE_DIR}/deploy/server.example.toml
        DESTINATION ${CMAKE_INSTALL_DOCDIR}/examples)
file(GLOB _ab_docs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/docs/*.md)
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${_ab_docs} DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(CODE "
  set(AB_SOURCE_DIR \"${PROJECT_SOURCE_DIR}\")
  set(AB_BINARY_DIR \"${PROJECT_BINARY_DIR}\")
  set(AB_BINDIR \"${CMAKE_INSTALL_BINDIR}\")
  set(AB_SYSCONFDIR \"${CMAKE_INSTALL_SYSCONFDIR}\")
  set(AB_DOCDIR \"${CMAKE_INSTALL_DOCDIR}\")
  include(\"${PROJECT_SOURCE_DIR}/deploy/packaging/install_time.cmake\")")

# The package. CPack stages it as `DESTDIR=<staging> cmake --install --prefix /usr` would
# (CPACK_SET_DESTDIR with CPACK_INSTALL_PREFIX), so the install-time rules see the prefix the
# package really has: the units name /usr/bin, the config is /etc/alicebench/server.toml.
set(ALICEBENCH_PACKAGE_MAINTAINER "alicebench developers <alicebench@localhost.invalid>"
    CACHE STRING "The Maintainer field of the Debian package")
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME alicebench)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
    "Monte-Carlo benchmark service for online control of unknown linear systems")
set(CPACK_PACKAGE_DESCRIPTION
    "alicebench-server (gRPC, SQLite store, TBB trial engine) and the alicebench CLI, with\n\
systemd units for the server and for scheduled regression suites. The units are installed but\n\
not enabled; the package makes the alicebench system user and /var/lib/alicebench.")
set(CPACK_SET_DESTDIR ON)
set(CPACK_INSTALL_PREFIX /usr)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "${ALICEBENCH_PACKAGE_MAINTAINER}")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
# Runtime dependencies from the binaries' shared libraries (dpkg-shlibdeps, of dpkg-dev), and
# passwd for the maintainer scripts' useradd, groupadd and userdel.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "passwd")
# The config the install-time rules put in /etc (the package's sysconfdir) is a conffile.
file(WRITE ${PROJECT_BINARY_DIR}/packaging/conffiles "/etc/alicebench/server.toml\n")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${PROJECT_SOURCE_DIR}/deploy/packaging/postinst
    ${PROJECT_SOURCE_DIR}/deploy/packaging/prerm
    ${PROJECT_SOURCE_DIR}/deploy/packaging/postrm
    ${PROJECT_BINARY_DIR}/packaging/conffiles)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
include(CPack)
