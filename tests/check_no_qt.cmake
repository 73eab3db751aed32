# The layering the includes must keep (docs/architecture.md):
# - no file under include/ or src/core includes a Qt header (the engine must not know Qt);
# - no file under src/app includes an OpenCV header (the app edits images through the engine's
#   pelt/image_edit.hpp, and does not link OpenCV itself).
# Run as: cmake -DROOT=<project root> -P check_no_qt.cmake
function(check_includes label regex)
  set(bad "")
  foreach(f IN LISTS ARGN)
    file(STRINGS "${f}" lines REGEX "${regex}")
    if(lines)
      list(APPEND bad "${f}: ${lines}")
    endif()
  endforeach()
  list(LENGTH ARGN n)
  if(n EQUAL 0)
    message(FATAL_ERROR "no files found for: ${label}")
  endif()
  if(bad)
    string(REPLACE ";" "\n" bad "${bad}")
    message(FATAL_ERROR "${label}:\n${bad}")
  endif()
  message(STATUS "checked ${n} files: no ${label}")
endfunction()

file(GLOB_RECURSE engine "${ROOT}/include/*" "${ROOT}/src/core/*")
check_includes("Qt headers in the Qt-free engine" "^[ \t]*#[ \t]*include[ \t]*[<\"](Q[A-Za-z]+|Qt[A-Za-z]*/)" ${engine})
file(GLOB_RECURSE app "${ROOT}/src/app/*.cpp" "${ROOT}/src/app/*.hpp")
check_includes("OpenCV headers in the app" "^[ \t]*#[ \t]*include[ \t]*[<\"]opencv" ${app})
