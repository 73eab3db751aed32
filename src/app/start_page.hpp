// The first screen: what Pelt is for, Open, the recent files and the bundled examples.
// Shown until a photo or project is opened.
#pragma once

#include <QString>
#include <QStringList>
#include <QWidget>

class QListWidget;
class QListWidgetItem;
class QLabel;

namespace pelt::app {

class StartPage : public QWidget {
    Q_OBJECT
public:
    explicit StartPage(QWidget* parent = nullptr);
    // Fills the lists again: the recent files that still exist, the examples found.
    void refresh();
    // The folder the examples are read from: $PELT_EXAMPLES_DIR, else an installed
    // share/pelt/examples beside the executable's bin folder, else the source tree's examples/
    // (a build tree); empty when there is none.
    static QString examplesFolder();
    QListWidget* examplesList() const { return examples_; }

signals:
    void openRequested();                 // the Open button
    void fileChosen(const QString& path);  // a recent file or an example

private:
    QListWidget* recent_;
    QListWidget* examples_;
    QLabel* recentLabel_;
    QLabel* examplesLabel_;
};

}  // namespace pelt::app
