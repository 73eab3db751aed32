// Shared by the app tests: every Qt warning (from any thread) is recorded, and a test function
// fails if any were seen since the last check. `ignore` says which messages are the test
// platform's and not the app's.
#pragma once

#include <QString>
#include <QStringList>
#include <QtTest>

#include <functional>
#include <mutex>

namespace pelt::test {

class QtWarnings {
public:
    static void install(std::function<bool(const QString&)> ignore = {}) {
        ignore_ = std::move(ignore);
        previous_ = qInstallMessageHandler(&QtWarnings::record);
    }
    static void uninstall() { qInstallMessageHandler(previous_); }
    // The warnings since the last call.
    static QStringList take() {
        const std::lock_guard lock(mutex_);
        return std::exchange(seen_, {});
    }

private:
    static void record(QtMsgType type, const QMessageLogContext& context, const QString& message) {
        if (!(ignore_ && ignore_(message)) && (type == QtWarningMsg || type == QtCriticalMsg || type == QtFatalMsg)) {
            const std::lock_guard lock(mutex_);
            seen_ << message;
        }
        if (previous_) previous_(type, context, message);
    }
    static inline std::mutex mutex_;
    static inline QStringList seen_;
    static inline QtMessageHandler previous_ = nullptr;
    static inline std::function<bool(const QString&)> ignore_;
};

}  // namespace pelt::test

// Fails the current test function if Qt warned since the last check.
#define PELT_FAIL_ON_QT_WARNINGS()                                                             \
    do {                                                                                         \
        const QStringList seen_ = pelt::test::QtWarnings::take();                               \
        if (!seen_.isEmpty()) QFAIL(qPrintable("Qt warned: " + seen_.join(" | ")));            \
    } while (0)
