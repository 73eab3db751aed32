// libFuzzer target for the evaluation's mesh reader (pelt/mesh.hpp): any bytes in, an InputError
// or a mesh out; never a crash, a sanitizer report, a hang or unbounded memory. Byte 0 picks the
// format (even: OFF, odd: OBJ), the rest is the file. A mesh that reads and that the front view
// accepts (check_mesh_view: covered, not stacked, not absurdly deep) is rendered in a 16 x 16
// view with one ray a pixel, as evaluate would picture it. Built with clang (cmake --preset
// fuzz); the same function replays corpus-mesh/ in the normal build (a ctest).
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "pelt/error.hpp"
#include "pelt/mesh.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
    if (size < 1) return 0;
    const std::string name = (data[0] & 1) ? "fuzz.obj" : "fuzz.off";
    std::istringstream in(std::string(reinterpret_cast<const char*>(data) + 1, size - 1));
    try {
        const pelt::Mesh mesh = pelt::read_mesh(in, size - 1, name, 200'000);
        pelt::check_mesh_view(mesh, name);
        pelt::MeshView view;
        view.size = 16;
        view.samples = 1;
        const pelt::MeshPicture pic = pelt::render_mesh(mesh, data[0] & 2 ? pelt::Material::Phong : pelt::Material::Lambert, view);
        (void)pic;
    } catch (const pelt::Error&) {
        // InputError for nearly every input
    }
    return 0;
}
