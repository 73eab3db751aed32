#include "layers_panel.hpp"

#include <QComboBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QListWidget>
#include <QPushButton>
#include <QVBoxLayout>

#include "paint_session.hpp"

namespace pelt::app {

LayersPanel::LayersPanel(PaintSession* session, QWidget* parent) : QWidget(parent), session_(session) {
    list_ = new QListWidget(this);
    list_->setObjectName("layerList");
    list_->setToolTip(tr("Topmost first. Double-click to rename; the box shows or hides the layer"));
    auto* buttons = new QHBoxLayout;
    const struct {
        const char* name;
        const char* text;
        const char* tip;
    } kButtons[] = {{"addLayer", QT_TR_NOOP("Add"), QT_TR_NOOP("A new strokes layer on top")},
                    {"removeLayer", QT_TR_NOOP("Remove"), QT_TR_NOOP("Remove the selected layer")},
                    {"duplicateLayer", QT_TR_NOOP("Duplicate"), QT_TR_NOOP("A copy of the selected layer, strokes and all")},
                    {"layerUp", QT_TR_NOOP("Up"), QT_TR_NOOP("Move the selected layer up")},
                    {"layerDown", QT_TR_NOOP("Down"), QT_TR_NOOP("Move the selected layer down")}};
    QPushButton* b[5];
    for (int i = 0; i < 5; ++i) {
        b[i] = new QPushButton(tr(kButtons[i].text), this);
        b[i]->setObjectName(kButtons[i].name);
        b[i]->setToolTip(tr(kButtons[i].tip));
        buttons->addWidget(b[i]);
    }
    connect(b[0], &QPushButton::clicked, this, &LayersPanel::addLayer);
    connect(b[1], &QPushButton::clicked, this, &LayersPanel::removeLayer);
    connect(b[2], &QPushButton::clicked, this, &LayersPanel::duplicateLayer);
    connect(b[3], &QPushButton::clicked, this, [this] { moveLayer(+1); });
    connect(b[4], &QPushButton::clicked, this, [this] { moveLayer(-1); });

    mode_ = new QComboBox(this);
    mode_->setObjectName("layerMode");
    mode_->addItem(tr("Strokes: fur where you paint"), int(LayerMode::Strokes));
    mode_->addItem(tr("Fill: fur over the whole matte"), int(LayerMode::Fill));
    model_ = new QComboBox(this);
    model_->setObjectName("layerModel");
    for (const char* m : {"kajiya-kay", "marschner", "chiang"}) model_->addItem(QString::fromLatin1(m), QString::fromLatin1(m));
    auto* form = new QFormLayout;
    form->addRow(tr("Mode"), mode_);
    form->addRow(tr("Shading"), model_);

    auto* layout = new QVBoxLayout(this);
    layout->addWidget(list_, 1);
    layout->addLayout(buttons);
    layout->addLayout(form);

    connect(list_, &QListWidget::currentRowChanged, this, [this](int row) {
        if (!quiet_ && row >= 0) session_->setActiveLayer(layerOfRow(row));
    });
    connect(list_, &QListWidget::itemChanged, this, [this](QListWidgetItem* item) {
        if (quiet_) return;
        const int l = layerOfRow(list_->row(item));
        const Layer& layer = session_->document().layers[std::size_t(l)];
        if ((item->checkState() == Qt::Checked) != layer.visible) setLayerVisible(l, item->checkState() == Qt::Checked);
        else if (item->text() != QString::fromStdString(layer.name)) renameLayer(l, item->text());
    });
    connect(mode_, &QComboBox::activated, this, [this] {
        auto layers = session_->document().layers;
        const int l = session_->layer();
        layers[std::size_t(l)].mode = LayerMode(mode_->currentData().toInt());
        session_->editLayers(std::move(layers), l, tr("Layer mode"));
    });
    connect(model_, &QComboBox::activated, this, [this] {
        auto layers = session_->document().layers;
        const int l = session_->layer();
        layers[std::size_t(l)].shading_model = model_->currentData().toString().toStdString();
        session_->editLayers(std::move(layers), l, tr("Layer shading model"));
    });
    connect(session_, &PaintSession::opened, this, &LayersPanel::refresh);
    connect(session_, &PaintSession::layersChanged, this, &LayersPanel::refresh);
    refresh();
}

int LayersPanel::rowOfLayer(int layer) const { return int(session_->document().layers.size()) - 1 - layer; }
int LayersPanel::layerOfRow(int row) const { return int(session_->document().layers.size()) - 1 - row; }

void LayersPanel::refresh() {
    quiet_ = true;
    // The rows are updated where they stand when the layers are as many as before: a rename
    // arrives while the list's editor is still closing, and must not delete the item it edits.
    const auto& layers = session_->document().layers;
    if (list_->count() != int(layers.size())) {
        list_->clear();
        for (std::size_t k = layers.size(); k-- > 0;) {
            auto* item = new QListWidgetItem(list_);
            item->setFlags(item->flags() | Qt::ItemIsEditable | Qt::ItemIsUserCheckable);
        }
    }
    for (std::size_t k = 0; k < layers.size(); ++k) {
        QListWidgetItem* item = list_->item(rowOfLayer(int(k)));
        const QString name = QString::fromStdString(layers[k].name);
        const Qt::CheckState check = layers[k].visible ? Qt::Checked : Qt::Unchecked;
        const QString tip = tr("%n strokes", nullptr, int(layers[k].strokes.size()));
        if (item->text() != name) item->setText(name);
        if (item->checkState() != check) item->setCheckState(check);
        if (item->toolTip() != tip) item->setToolTip(tip);
    }
    if (!layers.empty()) {
        const int l = std::clamp(session_->layer(), 0, int(layers.size()) - 1);
        list_->setCurrentRow(rowOfLayer(l));
        mode_->setCurrentIndex(layers[std::size_t(l)].mode == LayerMode::Strokes ? 0 : 1);
        model_->setCurrentIndex(std::max(0, model_->findData(QString::fromStdString(layers[std::size_t(l)].shading_model))));
    }
    setEnabled(session_->hasDocument());
    quiet_ = false;
}

void LayersPanel::addLayer() {
    auto layers = session_->document().layers;
    Layer l;
    l.name = tr("Fur %1").arg(layers.size() + 1).toStdString();
    l.defaults = session_->brush();
    layers.push_back(l);
    const int at = int(layers.size()) - 1;
    session_->editLayers(std::move(layers), at, tr("Add layer"));
}

void LayersPanel::removeLayer() {
    auto layers = session_->document().layers;
    if (layers.size() <= 1) return;  // a document keeps one layer to paint on
    const int l = session_->layer();
    layers.erase(layers.begin() + l);
    session_->editLayers(std::move(layers), std::max(0, l - 1), tr("Remove layer"));
}

void LayersPanel::duplicateLayer() {
    auto layers = session_->document().layers;
    const int l = session_->layer();
    Layer copy = layers[std::size_t(l)];
    copy.name += tr(" copy").toStdString();
    layers.insert(layers.begin() + l + 1, copy);
    session_->editLayers(std::move(layers), l + 1, tr("Duplicate layer"));
}

void LayersPanel::moveLayer(int delta) {
    auto layers = session_->document().layers;
    const int l = session_->layer(), to = l + delta;
    if (to < 0 || to >= int(layers.size())) return;
    std::swap(layers[std::size_t(l)], layers[std::size_t(to)]);
    session_->editLayers(std::move(layers), to, delta > 0 ? tr("Move layer up") : tr("Move layer down"));
}

void LayersPanel::renameLayer(int layer, const QString& name) {
    auto layers = session_->document().layers;
    if (name.trimmed().isEmpty()) {
        refresh();
        return;
    }
    layers[std::size_t(layer)].name = name.trimmed().toStdString();
    session_->editLayers(std::move(layers), layer, tr("Rename layer"));
}

void LayersPanel::setLayerVisible(int layer, bool visible) {
    auto layers = session_->document().layers;
    layers[std::size_t(layer)].visible = visible;
    session_->editLayers(std::move(layers), layer, visible ? tr("Show layer") : tr("Hide layer"));
}

}  // namespace pelt::app
