#include "depth_panel.hpp"

#include "pelt/document.hpp"

#include <cmath>

#include <QCheckBox>
#include <QComboBox>
#include <QDoubleSpinBox>
#include <QGridLayout>
#include <QGroupBox>
#include <QLabel>
#include <QPushButton>
#include <QSignalBlocker>
#include <QSlider>
#include <QVBoxLayout>

namespace pelt::app {

namespace {
constexpr int kLogSteps = 400;  // slider positions on a log scale
}  // namespace

DepthPanel::DepthPanel(QWidget* parent) : QWidget(parent) {
    auto* box = new QGroupBox(tr("Depth from luminance"), this);
    auto* grid = new QGridLayout(box);
    grid->setColumnStretch(1, 1);
    // Ranges are those an artist would use; pelt-cli accepts wider ones for experiments.
    spatial_ = addParam(grid, "sigmaSpatial", tr("Spatial sigma"),
                        tr("Bilateral spatial sigma, percent of the image width: larger smooths away more detail"),
                        0.1, 10.0, 1, tr(" %"), Scale::Log);
    intensity_ = addParam(grid, "sigmaIntensity", tr("Intensity sigma"),
                          tr("Bilateral intensity sigma, percent of the sigmoid range: larger blurs across edges"),
                          1.0, 100.0, 1, tr(" %"), Scale::Log);
    multiplier_ = addParam(grid, "multiplier", tr("Relief"),
                           tr("Depth multiplier: relief as a fraction of the object's size"), 0.0, 2.0, 2, {}, Scale::Linear);
    reshape_ = addParam(grid, "reshape", tr("Reshape"),
                        tr("Times the reshaping curve f(x) = 4x\u00b3 - 6x\u00b2 + 3x is applied: a rounder, cushion-like shape"),
                        0.0, 8.0, 0, {}, Scale::Linear);
    highlights_ = new QCheckBox(tr("Suppress highlights"), box);
    highlights_->setObjectName("suppressHighlights");
    highlights_->setToolTip(tr("Detect specular highlights and give them no weight, so they do not bulge"));
    grid->addWidget(highlights_, grid->rowCount(), 0, 1, 3);
    // How they are found (HighlightSettings::method): the order of the items is the enum's.
    highlightMethod_ = new QComboBox(box);
    highlightMethod_->setObjectName("highlightMethod");
    highlightMethod_->addItem(tr("Local: brighter than around them"));
    highlightMethod_->addItem(tr("Colour: the light's white on a one-coloured object"));
    highlightMethod_->setToolTip(tr("Local finds small, sharp highlights on any object. Colour separates the light's white from "
                                    "the object's own colour, broad highlights too, where the matte holds one coloured "
                                    "object (a grey one, or several colours, is left as it is). Not for fur with white in it: "
                                    "white looks to it like a highlight"));
    auto* methodLabel = new QLabel(tr("Found by"), box);
    methodLabel->setBuddy(highlightMethod_);
    const int methodRow = grid->rowCount();
    grid->addWidget(methodLabel, methodRow, 0);
    grid->addWidget(highlightMethod_, methodRow, 1, 1, 2);
    connect(highlights_, &QCheckBox::toggled, this, [this](bool on) {
        highlightMethod_->setEnabled(on);
        if (!quiet_) emit settingsChanged();
    });
    connect(highlightMethod_, &QComboBox::currentIndexChanged, this, [this] {
        if (!quiet_) emit settingsChanged();
    });

    auto* reset = new QPushButton(tr("Reset to defaults"), this);
    reset->setObjectName("resetDepth");
    connect(reset, &QPushButton::clicked, this, [this] { setSettings(pelt::DepthSettings{}); });

    auto* layout = new QVBoxLayout(this);
    layout->addWidget(box);
    layout->addWidget(reset, 0, Qt::AlignRight);
    layout->addStretch(1);

    quiet_ = true;
    setSettings(pelt::DepthSettings{});
    quiet_ = false;
}

DepthPanel::Param DepthPanel::addParam(QGridLayout* grid, const QString& name, const QString& label,
                                       const QString& tip, double min, double max, int decimals,
                                       const QString& suffix, Scale scale) {
    Param p;
    p.factor = std::pow(10.0, decimals);
    p.log = scale == Scale::Log;
    p.min = min;
    p.max = max;
    QWidget* parent = grid->parentWidget();
    p.slider = new QSlider(Qt::Horizontal, parent);
    p.slider->setObjectName(name + "Slider");
    p.slider->setRange(p.toSlider(min), p.toSlider(max));
    p.spin = new QDoubleSpinBox(parent);
    p.spin->setObjectName(name + "Spin");
    p.spin->setRange(min, max);
    p.spin->setDecimals(decimals);
    p.spin->setSingleStep(1.0 / p.factor);
    p.spin->setSuffix(suffix);
    p.spin->setKeyboardTracking(false);  // typing "12" must not compute for "1" first
    auto* text = new QLabel(label, parent);
    text->setBuddy(p.spin);
    for (QWidget* w : {static_cast<QWidget*>(text), static_cast<QWidget*>(p.slider), static_cast<QWidget*>(p.spin)})
        w->setToolTip(tip);
    const int row = grid->rowCount();
    grid->addWidget(text, row, 0);
    grid->addWidget(p.slider, row, 1);
    grid->addWidget(p.spin, row, 2);

    // Each widget updates the other without echoing back, then the panel reports one change.
    connect(p.slider, &QSlider::valueChanged, this, [this, p](int v) {
        const QSignalBlocker block(p.spin);
        const double before = p.spin->value();
        p.spin->setValue(p.fromSlider(v));
        // Neighbouring log-scale positions can round to the same value: nothing to recompute.
        if (!quiet_ && p.spin->value() != before) emit settingsChanged();
    });
    connect(p.spin, &QDoubleSpinBox::valueChanged, this, [this, p](double v) {
        const QSignalBlocker block(p.slider);
        p.slider->setValue(p.toSlider(v));
        if (!quiet_) emit settingsChanged();
    });
    return p;
}

void DepthPanel::showValue(const Param& p, double value) {
    const QSignalBlocker b1(p.slider), b2(p.spin);
    p.spin->setValue(value);  // clamps to the range and rounds to the decimals
    p.slider->setValue(p.toSlider(p.spin->value()));
}

int DepthPanel::Param::toSlider(double value) const {
    if (!log) return int(std::lround(value * factor));
    return int(std::lround(kLogSteps * std::log(value / min) / std::log(max / min)));
}

double DepthPanel::Param::fromSlider(int position) const {
    if (!log) return position / factor;
    return min * std::pow(max / min, double(position) / kLogSteps);
}

pelt::DepthSettings DepthPanel::settings() const {
    pelt::DepthSettings s = base_;  // what the panel does not show is kept as it was given
    s.sigma_spatial_pct = float(spatial_.spin->value());
    s.sigma_intensity_pct = float(intensity_.spin->value());
    s.multiplier = float(multiplier_.spin->value());
    s.reshape = int(std::lround(reshape_.spin->value()));
    s.suppress_highlights = highlights_->isChecked();
    s.highlights.method = highlightMethod_->currentIndex() == 1 ? pelt::HighlightMethod::Colour : pelt::HighlightMethod::Local;
    return s;
}

void DepthPanel::setSettings(const pelt::DepthSettings& s) {
    const pelt::DepthSettings before = settings();
    const bool was_quiet = quiet_;
    quiet_ = true;
    base_ = s;
    showValue(spatial_, s.sigma_spatial_pct);
    showValue(intensity_, s.sigma_intensity_pct);
    showValue(multiplier_, s.multiplier);
    showValue(reshape_, s.reshape);
    highlights_->setChecked(s.suppress_highlights);
    highlightMethod_->setCurrentIndex(s.highlights.method == pelt::HighlightMethod::Colour ? 1 : 0);
    highlightMethod_->setEnabled(s.suppress_highlights);
    quiet_ = was_quiet;
    const bool changed = !(before == settings());
    if (changed && !quiet_) emit settingsChanged();
}

}  // namespace pelt::app
