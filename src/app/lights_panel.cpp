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

#include <algorithm>
#include <cmath>

#include <QLineF>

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
    setToolTip(tr("Every direction a light can come from, seen from the camera: the centre is toward the camera, the dashed circle "
                  "the horizon, the rim straight behind. Circles are the lights the render uses (filled in front, hollow behind), "
                  "squares your own lights: drag one to turn it. Dragging a light from the photo makes the lights yours."));
}

void LightSphere::setLights(const LightRig& rig, const std::vector<DirectionalLight>& manual, int selected) {
    rig_ = rig;
    manual_ = manual;
    selected_ = selected;
    update();
}

QRectF LightSphere::disc() const {
    const double s = std::min(width(), height()) - 24.0;  // room for the markers on the rim (straight behind)
    return {(width() - s) / 2.0, (height() - s) / 2.0, s, s};
}

// The whole sphere of directions in one disc, by Lambert's azimuthal equal-area projection about
// the view direction: a direction at angle t from the camera's axis lies at radius sin(t / 2) of
// the disc's (the centre: toward the camera; the circle at sin 45 degrees: the horizon, where
// the light grazes the picture; the rim: straight behind). Lights in front and behind at the same
// image-plane direction, which a view of the front alone would draw on one spot, stay apart.
Vec3 LightSphere::directionAt(QPointF p) const {
    const QRectF d = disc();
    double x = (p.x() - d.center().x()) / (d.width() / 2), y = (p.y() - d.center().y()) / (d.height() / 2);
    double r = std::sqrt(x * x + y * y);
    if (r > 1.0) {
        x /= r;
        y /= r;
        r = 1.0;
    }
    if (r < 1e-9) return {0.0f, 0.0f, 1.0f};
    const double t = 2.0 * std::asin(std::min(1.0, r)), k = std::sin(t) / r;
    return {float(x * k), float(y * k), float(std::cos(t))};
}

QPointF LightSphere::pointOf(const Vec3& v) const {
    const double l = std::sqrt(double(v.x) * v.x + double(v.y) * v.y + double(v.z) * v.z);
    const QRectF d = disc();
    if (!(l > 0)) return d.center();
    const double z = std::clamp(double(v.z) / l, -1.0, 1.0), xy = std::sqrt(double(v.x) * v.x + double(v.y) * v.y) / l;
    const double r = std::sin(std::acos(z) / 2.0);
    const double kx = xy > 1e-9 ? double(v.x) / l / xy : 0.0, ky = xy > 1e-9 ? double(v.y) / l / xy : 0.0;
    return {d.center().x() + r * kx * d.width() / 2, d.center().y() + r * ky * d.height() / 2};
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
    // The horizon: inside it the lights in front of the picture, outside those behind it.
    const double h = std::sin(std::acos(0.0) / 2.0);
    p.setBrush(Qt::NoBrush);
    p.setPen(QPen(QColor(150, 150, 156), 1, Qt::DashLine));
    p.drawEllipse(d.center(), h * d.width() / 2, h * d.height() / 2);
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
    // A light from the photo (a circle that is no square's): the panel makes it the artist's.
    for (std::size_t i = 0; i < rig_.lights.size(); ++i) {
        const Light& l = rig_.lights[i];
        if (l.added) continue;
        const QPointF at = pointOf({l.direction.x, l.direction.y, l.direction.z});
        if (QLineF(at, e->position()).length() <= 8.0) {
            emit estimatedPressed(int(i));
            return;
        }
    }
}

void LightSphere::continueDragWith(int index) {
    if (index < 0 || index >= int(manual_.size())) return;
    dragging_ = selected_ = index;
    update();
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

    note_ = new QLabel(this);
    note_->setObjectName("lightsNote");
    note_->setWordWrap(true);
    auto* layout = new QVBoxLayout(this);
    layout->addWidget(sphere_, 1);
    layout->addWidget(note_);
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
    connect(sphere_, &LightSphere::estimatedPressed, this, [this](int i) {
        const int manual = makeLightsManual(i);
        if (manual < 0) return;
        emit sphere_->manualSelected(manual);
        sphere_->continueDragWith(manual);
    });
    connect(session_, &PaintSession::opened, this, [this] {
        converted_ = false;
        refresh();
    });
    connect(session_, &PaintSession::rebuilt, this, &LightsPanel::refresh);
    refresh();
}

void LightsPanel::edit(const LightSettings& s, const QString& what) { session_->setLightSettings(s, what); }

void LightsPanel::addManualLight() {
    if (!session_->hasDocument()) return;
    LightSettings s = session_->document().lights;
    // On top of the photo's lights: half as strong as the brightest of them, white, from the upper
    // left, so it brightens what it reaches without burning it out (the photo's lights all
    // together are the photo's own brightness); alone (Manual only), the unit light.
    DirectionalLight light;
    if (s.mode != LightMode::Manual) {
        float peak = 0.0f;
        for (const Light& l : session_->lights().lights)
            if (!l.added) peak = std::max({peak, l.colour.r, l.colour.g, l.colour.b});
        if (peak > 0.0f) light.intensity = std::max(0.01f, float(0.5 * peak / 3.14159265358979));
    }
    s.manual.push_back(light);
    if (s.mode == LightMode::Auto) s.mode = LightMode::Both;  // a new light must light something
    selected_ = int(s.manual.size()) - 1;
    edit(s, tr("Add light"));
}

int LightsPanel::makeLightsManual(int rigIndex) {
    if (!session_->hasDocument() || session_->document().lights.mode == LightMode::Manual) return -1;
    // Each light as the render has it (the calibration's scale in): colour x pi x intensity, the
    // intensity its brightest channel's share.
    LightSettings s = session_->document().lights;
    const LightRig& rig = session_->lights();
    std::vector<DirectionalLight> manual;
    int chosen = -1;
    for (std::size_t i = 0; i < rig.lights.size(); ++i) {
        const Light& l = rig.lights[i];
        if (l.added) continue;  // the artist's own follow, as they are
        const float peak = std::max({l.colour.r, l.colour.g, l.colour.b});
        if (!(peak > 0.0f)) continue;
        DirectionalLight m;
        m.direction = {l.direction.x, l.direction.y, l.direction.z};
        m.intensity = float(peak / 3.14159265358979);
        m.colour = {l.colour.r / peak, l.colour.g / peak, l.colour.b / peak};
        if (int(i) == rigIndex) chosen = int(manual.size());
        manual.push_back(m);
    }
    if (chosen < 0) return -1;
    if (s.mode == LightMode::Both) manual.insert(manual.end(), s.manual.begin(), s.manual.end());
    s.manual = std::move(manual);
    s.mode = LightMode::Manual;
    selected_ = chosen;
    edit(s, tr("Make the lights manual"));
    converted_ = true;
    refresh();
    return chosen;
}

QString LightsPanel::noteText() const {
    if (!session_->hasDocument()) return QString();
    const LightSettings& s = session_->document().lights;
    const LightRig& rig = session_->lights();
    const int added = int(std::count_if(rig.lights.begin(), rig.lights.end(), [](const Light& l) { return l.added; }));
    const int photo = int(rig.lights.size()) - added;
    auto lights = [this](int n) { return n == 1 ? tr("1 light") : tr("%1 lights").arg(n); };
    if (s.mode == LightMode::Manual)
        return (converted_ ? tr("The photo's lights are yours now: drag, colour and weigh them. ") : QString()) +
               tr("%1 of yours light the scene; the fur's colours from the photo are solved for them.").arg(lights(int(s.manual.size())));
    QString text = rig.neutral ? tr("The photo shows almost no background to tell its lights: %1 of a studio stand in (circles: a key, "
                                    "a fill, a rim, white). Drag one to make the lights yours.")
                                     .arg(lights(photo))
                               : tr("%1 estimated from the photo's background (circles): the fur's colours are solved for them. "
                                    "Drag one to make the lights yours.")
                                     .arg(lights(photo));
    if (s.mode == LightMode::Both && !s.manual.empty())
        text += QLatin1Char(' ') + tr("Yours (squares: %1) add light on top: they brighten the fur they reach.").arg(int(s.manual.size()));
    return text;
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
    note_->setText(noteText());
    setEnabled(session_->hasDocument());
    quiet_ = false;
}

}  // namespace pelt::app
