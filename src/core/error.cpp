#include "pelt/error.hpp"

namespace pelt {

InputError::InputError(std::string file, std::string reason)
    : Error(ErrorKind::Input, file + ": " + reason), file_(std::move(file)), reason_(std::move(reason)) {}

int exit_code_for(ErrorKind kind) noexcept {
    switch (kind) {
        case ErrorKind::Usage: return 2;
        case ErrorKind::Input: return 3;
        case ErrorKind::Processing:
        case ErrorKind::Cancelled: return 1;
    }
    return 1;
}

}  // namespace pelt
