// The lights dock: the lights estimated from the photo's background (how many, the gain for
// clipped photos, the ambient scale) shown as markers on a sphere, and manual directional lights
// added, dragged on that sphere, coloured and dimmed. Every change is one undoable step; the
// preview and the hair colours follow (the hairs are regrown on a worker).
#pragma once

#include <QWidget>

#include "pelt/document.hpp"
#include "pelt/lighting.hpp"

class QComboBox;
class QCheckBox;
class QDoubleSpinBox;
class QLabel;
class QPushButton;
class QSpinBox;

namespace pelt::app {

class PaintSession;

// A sphere seen from the camera (image space: x right, y down, z toward the viewer): each light
// is a marker where its direction meets the front of the sphere (lights behind it sit on the rim,
// hollow). Manual lights are handles: press one and drag to turn it.
class LightSphere : public QWidget {
    Q_OBJECT
public:
    explicit LightSphere(QWidget* parent = nullptr);
    void setLights(const LightRig& rig, const std::vector<DirectionalLight>& manual, int selected);
    QSize sizeHint() const override { return {220, 220}; }
    // The drag under way goes on with manual light `index` (after estimatedPressed made it one).
    void continueDragWith(int index);
    // The direction for a widget point (on the front hemisphere), and back.
    Vec3 directionAt(QPointF p) const;
    QPointF pointOf(const Vec3& d) const;

signals:
    void manualSelected(int index);
    void manualMoved(int index, pelt::Vec3 direction);   // while dragging
    void manualDropped(int index, pelt::Vec3 direction); // at the release: the undoable edit
    // A light of the rig that is no manual light (one estimated from the photo) was pressed: the
    // panel makes the lights the artist's own, and the drag goes on with that one.
    void estimatedPressed(int rigIndex);

protected:
    void paintEvent(QPaintEvent*) override;
    void mousePressEvent(QMouseEvent* e) override;
    void mouseMoveEvent(QMouseEvent* e) override;
    void mouseReleaseEvent(QMouseEvent* e) override;

private:
    QRectF disc() const;
    LightRig rig_;
    std::vector<DirectionalLight> manual_;
    int selected_ = -1, dragging_ = -1;
};

class LightsPanel : public QWidget {
    Q_OBJECT
public:
    explicit LightsPanel(PaintSession* session, QWidget* parent = nullptr);
    LightSphere* sphere() const { return sphere_; }
    void addManualLight();
    void removeManualLight();
    // The lights estimated from the photo become manual lights (Manual only, one undoable step),
    // the artist's own to turn, colour and weigh; the one at rigIndex is selected. Returns its
    // index among the manual lights (-1: nothing changed).
    int makeLightsManual(int rigIndex);
    QString noteText() const;

private:
    void refresh();
    void edit(const LightSettings& s, const QString& what);

    PaintSession* session_;
    LightSphere* sphere_ = nullptr;
    QComboBox* mode_ = nullptr;
    QSpinBox* count_ = nullptr;
    QDoubleSpinBox* gain_ = nullptr;
    QDoubleSpinBox* ambient_ = nullptr;
    QCheckBox* shared_ = nullptr;
    QDoubleSpinBox* intensity_ = nullptr;
    QPushButton* colour_ = nullptr;
    QPushButton* remove_ = nullptr;
    QLabel* note_ = nullptr;  // what the lights are, in words
    bool converted_ = false;  // the lights were made manual from the photo's by a drag
    int selected_ = -1;
    bool quiet_ = false;
};

}  // namespace pelt::app
