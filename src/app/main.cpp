// pelt: the desktop app. `pelt [IMAGE]` opens the window, with IMAGE if given.
#include <QApplication>
#include <QCommandLineParser>

#include "main_window.hpp"
#include "theme.hpp"

int main(int argc, char** argv) {
    QApplication app(argc, argv);
    QApplication::setOrganizationName(QStringLiteral("Pelt"));  // settings under Pelt/Pelt, not "Unknown Organization"
    QApplication::setApplicationName(QStringLiteral("Pelt"));
    QApplication::setApplicationVersion(QStringLiteral(PELT_VERSION));
    // The installed desktop entry and AppStream id (resources/io.github.pelt.Pelt.desktop): the
    // window manager and Wayland compositors match the window to it.
    QGuiApplication::setDesktopFileName(QStringLiteral("io.github.pelt.Pelt"));
    pelt::app::useDarkTheme(app);

    QCommandLineParser parser;
    parser.setApplicationDescription(QApplication::translate("main", "Paint fur directly into photographs."));
    parser.addHelpOption();
    parser.addVersionOption();
    parser.addPositionalArgument(QStringLiteral("IMAGE"), QApplication::translate("main", "Photo to open"),
                                 QStringLiteral("[IMAGE]"));
    parser.process(app);

    pelt::app::MainWindow window;
    window.show();
    // After show(), so an error box has a visible window to sit on.
    if (!parser.positionalArguments().isEmpty()) window.openFile(parser.positionalArguments().constFirst());
    else window.offerStartupRecovery();  // work a crashed session left, saved or not
    return app.exec();
}
