#include "lights_panel.hpp"

#include <QColorDialog>
#include <QComboBox>
#include <QCheckBox>
#include <QDoubleSpinBox>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QMouseEvent>
#include <QPainter>
#include <QPushButton>
#include <QRadialGradient>
#include <QSpinBox>
#include <QVBoxLayout>

#include <cmath>

#include "paint_session.hpp"

namespace pelt::app {

namespace {
QColor display(const Rgb& c, float scale) {
    const float m = std::max({c.r, c.g, c.b, 1e-6f});
    const float k = std::min(1.0f, scale) / m;
    return QColor::fromRgbF(std::clamp(c.r * k, 0.0f, 1.0f), std::clamp(c.g * k, 0.0f, 1.0f), std::clamp(c.b * k, 0.0f, 1.0f));
}
}  // namespace

LightSphere::LightSphere(QWidget* parent) : QWidget(parent) {
    setMinimumSize(160, 160);
    setToolTip(tr("Lights seen from the camera: filled markers in front, hollow ones behind. Drag a square (a manual light) to turn it"));
}

void LightSphere::setLights(const LightRig& rig, const std::vector<DirectionalLight>& manual, int selected) {
    rig_ = rig;
    manual_ = manual;
    selected_ = selected;
    update();
}

QRectF LightSphere::disc() const {
    const double s = std::min(width(), height()) - 16.0;
    return {(width() - s) / 2.0, (height() - s) / 2.0, s, s};
}

Vec3 LightSphere::directionAt(QPointF p) const {
    const QRectF d = disc();
    float x = float((p.x() - d.center().x()) / (d.width() / 2)), y = float((p.y() - d.center().y()) / (d.height() / 2));
    const float r2 = x * x + y * y;
    if (r2 > 1.0f) {
        const float r = std::sqrt(r2);
        x /= r;
        y /= r;
    }
    return {x, y, std::sqrt(std::max(0.0f, 1.0f - x * x - y * y))};
}

QPointF LightSphere::pointOf(const Vec3& v) const {
    const float l = std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
    const float x = l > 0 ? v.x / l : 0, y = l > 0 ? v.y / l : 0;
    const QRectF d = disc();
    return {d.center().x() + x * d.width() / 2, d.center().y() + y * d.height() / 2};
}

void LightSphere::paintEvent(QPaintEvent*) {
    QPainter p(this);
    p.setRenderHint(QPainter::Antialiasing);
    const QRectF d = disc();
    QRadialGradient g(d.center(), d.width() / 2, d.center() - QPointF(d.width() * 0.15, d.height() * 0.15));
    g.setColorAt(0, QColor(120, 120, 126));
    g.setColorAt(1, QColor(40, 40, 44));
    p.setBrush(g);
    p.setPen(QPen(QColor(90, 90, 96), 1));
    p.drawEllipse(d);
    float brightest = 1e-6f;
    for (const Light& l : rig_.lights) brightest = std::max({brightest, l.colour.r, l.colour.g, l.colour.b});
    for (const Light& l : rig_.lights) {
        const QPointF at = pointOf({l.direction.x, l.direction.y, l.direction.z});
        const double r = 3.0 + 5.0 * std::sqrt(std::max({l.colour.r, l.colour.g, l.colour.b}) / brightest);
        const QColor c = display(l.colour, 1.0f);
        if (l.direction.z >= 0) {
            p.setPen(QPen(Qt::black, 1));
            p.setBrush(c);
        } else {
            p.setPen(QPen(c, 2));
            p.setBrush(Qt::NoBrush);
        }
        p.drawEllipse(at, r, r);
    }
    for (std::size_t i = 0; i < manual_.size(); ++i) {
        const QPointF at = pointOf(manual_[i].direction);
        p.setPen(QPen(int(i) == selected_ ? QColor(255, 220, 80) : Qt::white, int(i) == selected_ ? 2.5 : 1.5));
        p.setBrush(display(manual_[i].colour, 1.0f));
        p.drawRect(QRectF(at.x() - 6, at.y() - 6, 12, 12));
    }
}

void LightSphere::mousePressEvent(QMouseEvent* e) {
    for (std::size_t i = manual_.size(); i-- > 0;) {
        const QPointF at = pointOf(manual_[i].direction);
        if (std::abs(at.x() - e->position().x()) <= 8 && std::abs(at.y() - e->position().y()) <= 8) {
            dragging_ = int(i);
            selected_ = int(i);
            emit manualSelected(int(i));
            update();
            return;
        }
    }
}

void LightSphere::mouseMoveEvent(QMouseEvent* e) {
    if (dragging_ < 0) return;
    manual_[std::size_t(dragging_)].direction = directionAt(e->position());
    emit manualMoved(dragging_, manual_[std::size_t(dragging_)].direction);
    update();
}

void LightSphere::mouseReleaseEvent(QMouseEvent* e) {
    if (dragging_ < 0) return;
    const int i = dragging_;
    dragging_ = -1;
    emit manualDropped(i, directionAt(e->position()));
}

LightsPanel::LightsPanel(PaintSession* session, QWidget* parent) : QWidget(parent), session_(session) {
    sphere_ = new LightSphere(this);
    sphere_->setObjectName("lightSphere");
    mode_ = new QComboBox(this);
    mode_->setObjectName("lightMode");
    mode_->addItem(tr("From the photo"), int(LightMode::Auto));
    mode_->addItem(tr("Manual only"), int(LightMode::Manual));
    mode_->addItem(tr("Both"), int(LightMode::Both));
    count_ = new QSpinBox(this);
    count_->setObjectName("lightCount");
    count_->setRange(1, 64);
    gain_ = new QDoubleSpinBox(this);
    gain_->setObjectName("lightGain");
    gain_->setRange(0, 100);
    gain_->setSingleStep(0.1);
    gain_->setToolTip(tr("Gain of the lights from the photo: above 1 for photos whose bright parts clipped"));
    ambient_ = new QDoubleSpinBox(this);
    ambient_->setObjectName("lightAmbient");
    ambient_->setRange(0, 100);
    ambient_->setSingleStep(0.1);
    shared_ = new QCheckBox(tr("One colour"), this);
    shared_->setObjectName("lightSharedColour");
    shared_->setToolTip(tr("The lights from the photo all take its background's overall colour, each at its own strength: "
                           "a green hedge on one side and a blue wall on the other do not tint the fur's hairs by the way each turns"));
    auto* form = new QFormLayout;
    form->addRow(tr("Lights"), mode_);
    form->addRow(tr("From the photo"), count_);
    form->addRow(tr("Gain"), gain_);
    form->addRow(tr("Ambient"), ambient_);
    form->addRow(QString(), shared_);

    auto* add = new QPushButton(tr("Add light"), this);
    add->setObjectName("addLight");
    remove_ = new QPushButton(tr("Remove"), this);
    remove_->setObjectName("removeLight");
    colour_ = new QPushButton(tr("Colour\u2026"), this);
    colour_->setObjectName("lightColour");
    intensity_ = new QDoubleSpinBox(this);
    intensity_->setObjectName("lightIntensity");
    intensity_->setRange(0, 1000);
    intensity_->setSingleStep(0.1);
    auto* manualRow = new QHBoxLayout;
    manualRow->addWidget(add);
    manualRow->addWidget(remove_);
    auto* selRow = new QHBoxLayout;
    selRow->addWidget(colour_);
    selRow->addWidget(new QLabel(tr("Intensity"), this));
    selRow->addWidget(intensity_);

    auto* layout = new QVBoxLayout(this);
    layout->addWidget(sphere_, 1);
    layout->addLayout(form);
    layout->addLayout(manualRow);
    layout->addLayout(selRow);

    auto settingsEdit = [this](const QString& what, auto&& change) {
        if (quiet_ || !session_->hasDocument()) return;
        LightSettings s = session_->document().lights;
        change(s);
        if (!(s == session_->document().lights)) edit(s, what);
    };
    connect(mode_, &QComboBox::activated, this, [this, settingsEdit] {
        settingsEdit(tr("Light mode"), [this](LightSettings& s) { s.mode = LightMode(mode_->currentData().toInt()); });
    });
    connect(count_, &QSpinBox::editingFinished, this, [this, settingsEdit] {
        settingsEdit(tr("Number of lights"), [this](LightSettings& s) { s.auto_count = count_->value(); });
    });
    connect(gain_, &QDoubleSpinBox::editingFinished, this, [this, settingsEdit] {
        settingsEdit(tr("Light gain"), [this](LightSettings& s) { s.auto_gain = float(gain_->value()); });
    });
    connect(ambient_, &QDoubleSpinBox::editingFinished, this, [this, settingsEdit] {
        settingsEdit(tr("Ambient light"), [this](LightSettings& s) { s.ambient = float(ambient_->value()); });
    });
    connect(shared_, &QCheckBox::toggled, this, [this, settingsEdit](bool on) {
        settingsEdit(tr("Lights of one colour"), [on](LightSettings& s) { s.auto_shared_colour = on; });
    });
    connect(intensity_, &QDoubleSpinBox::editingFinished, this, [this, settingsEdit] {
        settingsEdit(tr("Light intensity"), [this](LightSettings& s) {
            if (selected_ >= 0 && selected_ < int(s.manual.size())) s.manual[std::size_t(selected_)].intensity = float(intensity_->value());
        });
    });
    connect(colour_, &QPushButton::clicked, this, [this, settingsEdit] {
        const auto& manual = session_->document().lights.manual;
        if (selected_ < 0 || selected_ >= int(manual.size())) return;
        const Rgb c = manual[std::size_t(selected_)].colour;
        const QColor q = QColorDialog::getColor(QColor::fromRgbF(c.r, c.g, c.b), this, tr("Light colour"));
        if (!q.isValid()) return;
        settingsEdit(tr("Light colour"), [this, q](LightSettings& s) {
            s.manual[std::size_t(selected_)].colour = {float(q.redF()), float(q.greenF()), float(q.blueF())};
        });
    });
    connect(add, &QPushButton::clicked, this, &LightsPanel::addManualLight);
    connect(remove_, &QPushButton::clicked, this, &LightsPanel::removeManualLight);
    connect(sphere_, &LightSphere::manualSelected, this, [this](int i) {
        selected_ = i;
        refresh();
    });
    connect(sphere_, &LightSphere::manualDropped, this, [this, settingsEdit](int i, Vec3 d) {
        settingsEdit(tr("Move light"), [i, d](LightSettings& s) {
            if (i < int(s.manual.size())) s.manual[std::size_t(i)].direction = d;
        });
    });
    connect(session_, &PaintSession::opened, this, &LightsPanel::refresh);
    connect(session_, &PaintSession::rebuilt, this, &LightsPanel::refresh);
    refresh();
}

void LightsPanel::edit(const LightSettings& s, const QString& what) { session_->setLightSettings(s, what); }

void LightsPanel::addManualLight() {
    if (!session_->hasDocument()) return;
    LightSettings s = session_->document().lights;
    s.manual.push_back(DirectionalLight{});
    if (s.mode == LightMode::Auto) s.mode = LightMode::Both;  // a new light must light something
    selected_ = int(s.manual.size()) - 1;
    edit(s, tr("Add light"));
}

void LightsPanel::removeManualLight() {
    LightSettings s = session_->document().lights;
    if (selected_ < 0 || selected_ >= int(s.manual.size())) return;
    s.manual.erase(s.manual.begin() + selected_);
    selected_ = std::min(selected_, int(s.manual.size()) - 1);
    edit(s, tr("Remove light"));
}

void LightsPanel::refresh() {
    quiet_ = true;
    const LightSettings& s = session_->document().lights;
    mode_->setCurrentIndex(std::max(0, mode_->findData(int(s.mode))));
    count_->setValue(s.auto_count);
    gain_->setValue(s.auto_gain);
    ambient_->setValue(s.ambient);
    shared_->setChecked(s.auto_shared_colour);
    if (selected_ >= int(s.manual.size())) selected_ = int(s.manual.size()) - 1;
    const bool has = selected_ >= 0;
    remove_->setEnabled(has);
    colour_->setEnabled(has);
    intensity_->setEnabled(has);
    if (has) intensity_->setValue(s.manual[std::size_t(selected_)].intensity);
    sphere_->setLights(session_->lights(), s.manual, selected_);
    setEnabled(session_->hasDocument());
    quiet_ = false;
}

}  // namespace pelt::app
