# What an installed wall needs besides the programs: the launcher, the shipped configs and
# scenes, the inventory example, the namespace test-host script and the systemd user unit
# templates. Shaders need no files: they are compiled into the programs.
set(SPECULUM_DATADIR ${CMAKE_INSTALL_DATADIR}/speculum)
install(PROGRAMS speculum-wall DESTINATION ${CMAKE_INSTALL_BINDIR})
file(GLOB SPECULUM_CONFIGS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/config/*.toml)
install(FILES ${SPECULUM_CONFIGS} DESTINATION ${SPECULUM_DATADIR}/config)
file(GLOB SPECULUM_SCENES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scenes/*.toml)
install(FILES ${SPECULUM_SCENES} DESTINATION ${SPECULUM_DATADIR}/scenes)
install(FILES inventory/README.md inventory/paper-dome.toml
        DESTINATION ${SPECULUM_DATADIR}/inventory)
install(PROGRAMS netns-cluster.sh DESTINATION ${SPECULUM_DATADIR})
# The USB warp board's permissions (README "USB warp board"): udev's own path, never multiarch.
install(FILES udev/70-speculum-warp-board.rules DESTINATION lib/udev/rules.d)
install(FILES lib/cluster.sh DESTINATION ${SPECULUM_DATADIR}/lib)

# The units name the programs by their installed path, which is known only at install time
# (`cmake --install --prefix P`, CPack's /usr): they are configured then.
foreach(unit speculum-node@.service speculum-master.service)
    install(CODE "
        set(CMAKE_INSTALL_FULL_BINDIR \"\${CMAKE_INSTALL_PREFIX}/${CMAKE_INSTALL_BINDIR}\")
        configure_file(\"${CMAKE_CURRENT_SOURCE_DIR}/systemd/${unit}.in\"
                       \"${CMAKE_CURRENT_BINARY_DIR}/systemd/${unit}\" @ONLY)")
    install(FILES ${CMAKE_CURRENT_BINARY_DIR}/systemd/${unit}
            DESTINATION lib/systemd/user) # systemd's path, never multiarch
endforeach()
install(FILES ${PROJECT_SOURCE_DIR}/README.md DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/speculum)
