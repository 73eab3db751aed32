// The layers dock: the document's fur layers, topmost first. Add, remove, duplicate, move up and
// down, rename (double-click), hide (the check box), the layer's mode (fill or strokes) and
// shading model; the selected layer is where strokes go. Every change is one undoable step.
#pragma once

#include <QWidget>

class QComboBox;
class QListWidget;
class QPushButton;

namespace pelt::app {

class PaintSession;

class LayersPanel : public QWidget {
    Q_OBJECT
public:
    explicit LayersPanel(PaintSession* session, QWidget* parent = nullptr);
    QListWidget* list() const { return list_; }

    // The actions of the buttons, for shortcuts and tests.
    void addLayer();
    void removeLayer();
    void duplicateLayer();
    void moveLayer(int delta);  // +1: up (toward the top of the stack)
    void renameLayer(int layer, const QString& name);
    void setLayerVisible(int layer, bool visible);

private:
    void refresh();
    int rowOfLayer(int layer) const;
    int layerOfRow(int row) const;

    PaintSession* session_;
    QListWidget* list_ = nullptr;
    QComboBox* mode_ = nullptr;
    QComboBox* model_ = nullptr;
    bool quiet_ = false;
};

}  // namespace pelt::app
