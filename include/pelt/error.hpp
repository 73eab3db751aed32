// Errors as values with messages a user can act on: which file, what is wrong.
#pragma once

#include <stdexcept>
#include <string>

namespace pelt {

// What kind of failure an error is; pelt-cli maps each kind to an exit code.
enum class ErrorKind {
    Processing,  // the input was fine but the work failed (exit 1)
    Usage,       // a bad value or flag from the caller (exit 2)
    Input,       // a bad input file: missing, unreadable, corrupt, too large (exit 3)
    Cancelled,   // the caller asked the work to stop (exit 1)
};

class Error : public std::runtime_error {
public:
    Error(ErrorKind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
    ErrorKind kind() const noexcept { return kind_; }

private:
    ErrorKind kind_;
};

// A problem with one input file. what() reads "FILE: REASON".
class InputError : public Error {
public:
    InputError(std::string file, std::string reason);
    const std::string& file() const noexcept { return file_; }
    const std::string& reason() const noexcept { return reason_; }

private:
    std::string file_;
    std::string reason_;
};

// A bad parameter value (for example a negative sigma).
class UsageError : public Error {
public:
    explicit UsageError(const std::string& message) : Error(ErrorKind::Usage, message) {}
};

class ProcessingError : public Error {
public:
    explicit ProcessingError(const std::string& message) : Error(ErrorKind::Processing, message) {}
};

class CancelledError : public Error {
public:
    CancelledError() : Error(ErrorKind::Cancelled, "cancelled") {}
};

// Exit code for pelt-cli: 0 success, 1 processing failure, 2 usage error, 3 bad input file.
int exit_code_for(ErrorKind kind) noexcept;

}  // namespace pelt
