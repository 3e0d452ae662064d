# (b) The real-time executable.

# OpenIGTLink (Debian's libopenigtlink-dev ships a config file in
# /usr/lib/openigtlink but no imported target): wrap it in one.
find_package(OpenIGTLink QUIET CONFIG)
if(OpenIGTLink_FOUND)
  find_library(OITRACK_IGTL_LIBRARY NAMES OpenIGTLink HINTS ${OpenIGTLink_LIBRARY_DIRS})
endif()
if(OpenIGTLink_FOUND AND OITRACK_IGTL_LIBRARY)
  add_library(oitrack_igtl INTERFACE)
  add_library(oitrack::igtl ALIAS oitrack_igtl)
  target_include_directories(oitrack_igtl SYSTEM INTERFACE ${OpenIGTLink_INCLUDE_DIRS})
  target_link_libraries(oitrack_igtl INTERFACE ${OITRACK_IGTL_LIBRARY} Threads::Threads)
  message(STATUS "oitrack-rt: OpenIGTLink ${OpenIGTLink_VERSION_MAJOR}.${OpenIGTLink_VERSION_MINOR} (${OITRACK_IGTL_LIBRARY})")
else()
  message(STATUS "oitrack-rt: OpenIGTLink not found; --igtl disabled (apt-get install libopenigtlink-dev)")
endif()

add_executable(oitrack-rt src/app/main.cpp)
target_link_libraries(oitrack-rt PRIVATE oitrack::core)
target_compile_definitions(oitrack-rt PRIVATE OITRACK_VERSION="${PROJECT_VERSION}")
if(TARGET oitrack::igtl)
  target_link_libraries(oitrack-rt PRIVATE oitrack::igtl)
  target_compile_definitions(oitrack-rt PRIVATE OITRACK_WITH_IGTL=1)
endif()
if(SKBUILD)
  install(TARGETS oitrack-rt DESTINATION ${SKBUILD_SCRIPTS_DIR})
endif()
