#include "start_page.hpp"

#include <QCoreApplication>
#include <QDir>
#include <QFileInfo>
#include <QHBoxLayout>
#include <QIcon>
#include <QLabel>
#include <QListWidget>
#include <QPixmap>
#include <QPushButton>
#include <QSettings>
#include <QVBoxLayout>

#include "pelt/project.hpp"
#include "qt_image.hpp"

namespace pelt::app {

namespace {
constexpr int kPathRole = Qt::UserRole + 1;

QListWidget* file_list(const QString& name, QWidget* parent) {
    auto* list = new QListWidget(parent);
    list->setObjectName(name);
    list->setIconSize(QSize(96, 96));
    list->setUniformItemSizes(false);
    list->setSelectionMode(QAbstractItemView::SingleSelection);
    return list;
}

}  // namespace

StartPage::StartPage(QWidget* parent) : QWidget(parent) {
    setObjectName("startPage");
    auto* title = new QLabel(tr("<h1>Pelt</h1><p>Paint fur directly into a photograph: open a photo, paint strokes, and fur "
                                "grows where you paint, along the stroke and over the shape of the object, lit by the "
                                "photo's own light.</p>"),
                             this);
    title->setWordWrap(true);
    auto* open = new QPushButton(tr("Open a photo or project\u2026"), this);
    open->setObjectName("startOpen");
    open->setDefault(true);
    auto* hint = new QLabel(tr("PNG, JPEG, TIFF or EXR photos, Pelt projects (.pelt) and documents (.json); you can also drop a "
                               "file on the window. Ctrl+O opens one later."),
                            this);
    hint->setWordWrap(true);
    recentLabel_ = new QLabel(tr("<b>Recent</b>"), this);
    recent_ = file_list("startRecent", this);
    examplesLabel_ = new QLabel(tr("<b>Examples</b>"), this);
    examples_ = file_list("startExamples", this);

    auto* lists = new QHBoxLayout;
    auto* left = new QVBoxLayout;
    left->addWidget(recentLabel_);
    left->addWidget(recent_);
    auto* right = new QVBoxLayout;
    right->addWidget(examplesLabel_);
    right->addWidget(examples_);
    lists->addLayout(left);
    lists->addLayout(right);

    auto* column = new QVBoxLayout;
    column->addWidget(title);
    column->addWidget(open, 0, Qt::AlignLeft);
    column->addWidget(hint);
    column->addLayout(lists, 1);
    auto* outer = new QHBoxLayout(this);
    outer->addStretch(1);
    outer->addLayout(column, 4);
    outer->addStretch(1);

    connect(open, &QPushButton::clicked, this, &StartPage::openRequested);
    for (QListWidget* list : {recent_, examples_})
        connect(list, &QListWidget::itemActivated, this,
                [this](QListWidgetItem* item) { emit fileChosen(item->data(kPathRole).toString()); });
    refresh();
}

QString StartPage::examplesFolder() {
    const QString env = qEnvironmentVariable("PELT_EXAMPLES_DIR");
    if (!env.isEmpty() && QFileInfo(env).isDir()) return env;
    const QString installed = QCoreApplication::applicationDirPath() + "/../share/pelt/examples";
    if (QFileInfo(installed).isDir()) return QDir(installed).canonicalPath();
#ifdef PELT_SOURCE_EXAMPLES_DIR
    if (QFileInfo(QStringLiteral(PELT_SOURCE_EXAMPLES_DIR)).isDir()) return QStringLiteral(PELT_SOURCE_EXAMPLES_DIR);
#endif
    return {};
}

void StartPage::refresh() {
    recent_->clear();
    for (const QString& f : QSettings().value("recentFiles").toStringList()) {
        const QFileInfo info(f);
        if (!info.isFile()) continue;
        auto* item = new QListWidgetItem(tr("%1\n%2").arg(info.fileName(), QDir::toNativeSeparators(info.absolutePath())), recent_);
        item->setData(kPathRole, info.absoluteFilePath());
        if (is_project_path(QDir::toNativeSeparators(f).toStdString())) item->setIcon(project_icon(f));
        else item->setIcon(QIcon(QPixmap(f).scaled(96, 96, Qt::KeepAspectRatio, Qt::SmoothTransformation)));
    }
    if (recent_->count() == 0) {
        auto* none = new QListWidgetItem(tr("Nothing opened yet"), recent_);
        none->setFlags(Qt::NoItemFlags);
    }
    examples_->clear();
    const QString folder = examplesFolder();
    if (!folder.isEmpty())
        for (const QFileInfo& info : QDir(folder).entryInfoList({"*.pelt"}, QDir::Files, QDir::Name)) {
            auto* item = new QListWidgetItem(info.completeBaseName().replace('_', ' '), examples_);
            item->setData(kPathRole, info.absoluteFilePath());
            item->setIcon(project_icon(info.absoluteFilePath()));
        }
    examplesLabel_->setVisible(examples_->count() > 0);
    examples_->setVisible(examples_->count() > 0);
}

}  // namespace pelt::app
