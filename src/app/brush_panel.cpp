#include "brush_panel.hpp"

#include <QCheckBox>
#include <QColorDialog>
#include <QComboBox>
#include <QDir>
#include <QDoubleSpinBox>
#include <QFile>
#include <QGridLayout>
#include <QGroupBox>
#include <QIcon>
#include <QInputDialog>
#include <QPixmap>
#include <QLabel>
#include <QLineEdit>
#include <QRegularExpression>
#include <QPushButton>
#include <QSignalBlocker>
#include <QSlider>
#include <QToolButton>
#include <QCoreApplication>
#include <QStandardPaths>
#include <QVBoxLayout>

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "hair_canvas.hpp"
#include "paint_session.hpp"
#include "pelt/document_json.hpp"
#include "pelt/error.hpp"

// The shipped presets live in the resources of pelt_app_lib, a static library: registered by hand.
static void initPeltResources() { Q_INIT_RESOURCE(resources); }

namespace pelt::app {

namespace {
constexpr int kSteps = 1000;

QString userPresetDir() { return QStandardPaths::writableLocation(QStandardPaths::AppDataLocation) + "/presets"; }

// Linear colours shown as their sRGB swatch (pelt/image.hpp's transfer functions).
QColor toQColor(const Rgb& c) { return QColor(linear_to_srgb8(c.r), linear_to_srgb8(c.g), linear_to_srgb8(c.b)); }

Rgb fromQColor(const QColor& q) {
    return {srgb8_to_linear((unsigned char)q.red()), srgb8_to_linear((unsigned char)q.green()), srgb8_to_linear((unsigned char)q.blue())};
}
}  // namespace

BrushPreset parse_preset(const QByteArray& bytes, const QString& source) {
    const std::string name = source.toStdString();
    const nlohmann::json j = parse_json_text(std::string_view(bytes.constData(), std::size_t(bytes.size())), name);
    if (!j.is_object()) throw InputError(name, "a brush preset is a JSON object");
    BrushPreset p;
    p.name = QString::fromStdString(j.value("name", std::string("Preset")));
    if (j.contains("radius")) {
        if (!j["radius"].is_number() || !(j["radius"].get<double>() > 0) || j["radius"].get<double>() > 2000)
            throw InputError(name, "radius: must be a number in (0, 2000]");
        p.radius = j["radius"].get<float>();
    }
    // The parameters are checked by the document reader: a one-layer document whose defaults they are.
    nlohmann::json doc = {{"format", "pelt-document"}, {"version", "1.0"}, {"photo", "preset.png"},
                          {"layers", nlohmann::json::array({{{"defaults", j.value("params", nlohmann::json::object())}}})}};
    const Document d = parse_document(doc, name);
    p.params = d.layers.at(0).defaults;
    return p;
}

QByteArray preset_json(const BrushPreset& preset) {
    Document d;
    Layer l;
    l.defaults = preset.params;
    d.layers.push_back(l);
    const nlohmann::json params = to_json(d)["layers"][0]["defaults"];
    const nlohmann::json j = {{"name", preset.name.toStdString()}, {"radius", preset.radius}, {"params", params}};
    return QByteArray::fromStdString(j.dump(2) + "\n");
}

BrushPanel::BrushPanel(PaintSession* session, QWidget* parent) : QWidget(parent), session_(session) {
    initPeltResources();
    auto* layout = new QVBoxLayout(this);

    auto* presetRow = new QHBoxLayout;
    presets_ = new QComboBox(this);
    presets_->setObjectName("brushPresets");
    presets_->setToolTip(tr("Brush presets: the shipped ones and your own"));
    auto* save = new QPushButton(tr("Save\u2026"), this);
    save->setObjectName("savePreset");
    save->setToolTip(tr("Save the current brush as a preset"));
    presetRow->addWidget(presets_, 1);
    presetRow->addWidget(save);
    layout->addLayout(presetRow);
    connect(save, &QPushButton::clicked, this, &BrushPanel::savePreset);
    connect(presets_, &QComboBox::activated, this, [this](int i) {
        if (i >= 0 && std::size_t(i) < presetList_.size()) applyPreset(presetList_[std::size_t(i)]);
    });

    auto* box = new QGroupBox(tr("Grow brush: the next stroke"), this);
    box->setObjectName("brushBox");
    box_ = box;
    auto* grid = new QGridLayout(box);
    grid->setColumnStretch(1, 1);
    radius_ = new QDoubleSpinBox(box);
    radius_->setObjectName("brushRadius");
    radius_->setRange(1, 2000);
    radius_->setDecimals(0);
    radius_->setSuffix(tr(" px"));
    radius_->setToolTip(tr("Brush radius in photo pixels ([ and ], or Shift-drag on the canvas)"));
    grid->addWidget(new QLabel(tr("Radius"), box), 0, 0);
    grid->addWidget(radius_, 0, 2);
    tagRow(grid, 0, Radius);
    connect(radius_, &QDoubleSpinBox::valueChanged, this, [this](double v) {
        if (quiet_) return;
        if (const Stroke* st = session_->selectedStrokeData())
            session_->editSelectedStroke(st->params, float(v), st->smoothing, tr("Stroke radius"));
        else session_->setBrushRadius(float(v));
    });
    smoothing_ = addFraction(grid, "smoothing", tr("Smoothing"),
                             tr("How much the stroke's path is smoothed: 0 keeps it as drawn, 1 evens out a shaky hand"));
    tagRow(grid, grid->rowCount() - 1, Smoothing);
    connect(smoothing_, &QDoubleSpinBox::valueChanged, this, [this](double v) {
        if (quiet_) return;
        if (const Stroke* st = session_->selectedStrokeData())
            session_->editSelectedStroke(st->params, st->radius, float(v), tr("Stroke smoothing"));
        else session_->setSmoothing(float(v));
    });
    // Which way a grow stroke's hairs run: along the stroke (a hair brush), or along the strands
    // the photo shows under it (paint where fur grows and how long; the photo says which way).
    direction_ = new QComboBox(box);
    direction_->setObjectName("strokeDirection");
    direction_->addItem(tr("Along the stroke"));
    direction_->addItem(tr("Along the photo's strands"));
    direction_->setToolTip(tr("Grow: the hairs follow the stroke, or the strands the photo shows under it (where it shows none, the stroke)"));
    {
        const int row = grid->rowCount();
        grid->addWidget(new QLabel(tr("Direction"), box), row, 0);
        grid->addWidget(direction_, row, 1, 1, 2);
        tagRow(grid, row, Direction);
    }
    connect(direction_, &QComboBox::activated, this, [this](int i) {
        if (quiet_) return;
        session_->setStrokeDirection(i == 1 ? StrokeDirection::Photo : StrokeDirection::Stroke);
    });
    // The hair parameters' sliders, from the one table of them (pelt/parameters.hpp); the less
    // used ones under "More", folded away until asked for.
    for (const Param<HairParams>& p : hair_parameters())
        if (p.on_slider() && !p.advanced && std::holds_alternative<float HairParams::*>(p.member)) {
            addRow(grid, p);
            tagRow(grid, grid->rowCount() - 1, Hair);
        }
    mapValue_ = addFraction(grid, "mapValue", tr("Map value"),
                            tr("What the length and density map brushes paint: the share of the layer's length or density (1: all of it)"));
    tagRow(grid, grid->rowCount() - 1, MapValue);
    connect(mapValue_, &QDoubleSpinBox::valueChanged, this, [this](double v) {
        if (!quiet_) session_->setMapValue(float(v));
    });
    auto* tilt = new QCheckBox(tr("Pen tilt lays the hair flat"), box);
    tilt->setObjectName("useTilt");
    tilt->setToolTip(tr("With a tablet: the more the pen leans, the flatter the hair lies (upright: the flatness above)"));
    tilt->setChecked(session_->useTilt());
    grid->addWidget(tilt, grid->rowCount(), 0, 1, 3);
    parts_.push_back({Tilt, tilt});
    connect(tilt, &QCheckBox::toggled, this, [this](bool on) { session_->setUseTilt(on); });
    rootColour_ = new QPushButton(tr("Root colour"), box);
    rootColour_->setObjectName("rootColour");
    tipColour_ = new QPushButton(tr("Tip colour"), box);
    tipColour_->setObjectName("tipColour");
    const int r = grid->rowCount();
    grid->addWidget(rootColour_, r, 0, 1, 2);
    grid->addWidget(tipColour_, r, 2);
    tagRow(grid, r, Colours);
    connect(rootColour_, &QPushButton::clicked, this, [this] { pickColour(false); });
    connect(tipColour_, &QPushButton::clicked, this, [this] { pickColour(true); });
    auto* more = new QToolButton(box);
    more->setObjectName("moreParameters");
    more->setText(tr("More"));
    more->setCheckable(true);
    more->setToolButtonStyle(Qt::ToolButtonTextBesideIcon);
    more->setArrowType(Qt::RightArrow);
    more->setAutoRaise(true);
    grid->addWidget(more, grid->rowCount(), 0, 1, 3);
    parts_.push_back({Hair, more});
    moreButton_ = more;
    auto* moreBox = new QWidget(box);
    moreBox->setObjectName("moreBox");
    auto* moreGrid = new QGridLayout(moreBox);
    moreGrid->setContentsMargins(0, 0, 0, 0);
    moreGrid->setColumnStretch(1, 1);
    for (const Param<HairParams>& p : hair_parameters())
        if (p.on_slider() && p.advanced && std::holds_alternative<float HairParams::*>(p.member)) addRow(moreGrid, p);
    moreBox->setVisible(false);
    moreBox_ = moreBox;
    grid->addWidget(moreBox, grid->rowCount(), 0, 1, 3);
    connect(more, &QToolButton::toggled, this, [more, moreBox](bool on) {
        more->setArrowType(on ? Qt::DownArrow : Qt::RightArrow);
        moreBox->setVisible(on);
    });
    layout->addWidget(box);
    layout->addStretch(1);

    loadPresets();
    presets_->setPlaceholderText(tr("Presets…"));
    presets_->setCurrentIndex(-1);
    connect(session_, &PaintSession::opened, this, [this] {
        // The length's range (photo pixels) follows the photo: up to a quarter of sqrt(W x H),
        // 200 px at least (250 at 1 megapixel, 1 225 at 24).
        const Image& photo = session_->photo();
        const double size = std::sqrt(double(photo.width()) * double(photo.height()));
        for (Row& row : rows_)
            if (row.field == &HairParams::length) {
                row.max = std::max(200.0, std::round(0.25 * size));
                row.box->setMaximum(row.max);
            }
        refresh();
    });
    connect(session_, &PaintSession::brushChanged, this, &BrushPanel::refresh);
    connect(session_, &PaintSession::selectionChanged, this, &BrushPanel::refresh);
    connect(session_, &PaintSession::toolChanged, this, &BrushPanel::refresh);
    refresh();
}

HairParams BrushPanel::shown() const {
    const Stroke* st = session_->selectedStrokeData();
    return st ? st->params : session_->brush();
}

void BrushPanel::setShown(const HairParams& params, const QString& what) {
    // A selected stroke is edited; otherwise the brush (the active layer's defaults). Either is
    // one undoable step, a slider's drag merged into one.
    if (const Stroke* st = session_->selectedStrokeData())
        session_->editSelectedStroke(params, st->radius, st->smoothing, tr("Stroke %1").arg(what));
    else session_->setBrush(params, tr("Brush %1").arg(what));
}

QDoubleSpinBox* BrushPanel::addFraction(QGridLayout* grid, const QString& name, const QString& label, const QString& tip) {
    // A value from 0 to 1 in steps of 0.05, on a row of its own: label left, field right.
    auto* box = new QDoubleSpinBox;
    box->setObjectName(name);
    box->setRange(0, 1);
    box->setDecimals(2);
    box->setSingleStep(0.05);
    box->setToolTip(tip);
    const int r = grid->rowCount();
    grid->addWidget(new QLabel(label), r, 0);
    grid->addWidget(box, r, 2);
    return box;
}

void BrushPanel::addRow(QGridLayout* grid, const Param<HairParams>& param) {
    const QString name = QString::fromStdString(parameter_control_name(param.key));
    const QString label = QCoreApplication::translate("pelt::HairParams", param.label);
    QString tip = QCoreApplication::translate("pelt::HairParams", param.tooltip);
    const double min = param.slider_min, max = param.slider_max;
    const int decimals = param.decimals;
    const auto field = std::get<float HairParams::*>(param.member);
    Row row;
    row.field = field;
    row.min = min;
    row.max = max;
    row.slider = new QSlider(Qt::Horizontal);
    row.slider->setObjectName(name + "Slider");
    row.slider->setRange(0, kSteps);
    row.slider->setToolTip(tip);
    row.box = new QDoubleSpinBox;
    row.box->setObjectName(name);
    row.box->setRange(min, max);
    row.box->setDecimals(decimals);
    row.box->setSingleStep(std::pow(10.0, -decimals));
    row.box->setToolTip(tip);
    if (*param.unit) row.box->setSuffix(" " + QString::fromLatin1(param.unit));
    const int r = grid->rowCount();
    auto* l = new QLabel(label);
    l->setToolTip(tip);
    grid->addWidget(l, r, 0);
    grid->addWidget(row.slider, r, 1);
    grid->addWidget(row.box, r, 2);
    QSlider* s = row.slider;
    QDoubleSpinBox* b = row.box;
    const std::size_t index = rows_.size();  // the range is read when used: it follows the photo (setPhotoSize)
    connect(s, &QSlider::valueChanged, this, [this, b, s, index](int v) {
        if (s->signalsBlocked()) return;
        const QSignalBlocker block(s);
        const Row& r = rows_[index];
        b->setValue(r.min + (r.max - r.min) * double(v) / kSteps);
    });
    const QString what = label.toLower();
    connect(b, &QDoubleSpinBox::valueChanged, this, [this, s, index, field, what](double v) {
        {
            const QSignalBlocker block(s);
            const Row& r = rows_[index];
            s->setValue(int(std::lround((v - r.min) / (r.max - r.min) * kSteps)));
        }
        if (quiet_) return;
        HairParams p = shown();
        p.*field = float(v);
        setShown(p, what);
    });
    rows_.push_back(row);
}

void BrushPanel::tagRow(QGridLayout* grid, int row, Part part) {
    for (int c = 0; c < grid->columnCount(); ++c)
        if (QLayoutItem* item = grid->itemAtPosition(row, c))
            if (QWidget* w = item->widget(); w && std::none_of(parts_.begin(), parts_.end(), [w](const auto& p) { return p.second == w; }))
                parts_.push_back({part, w});
}

void BrushPanel::setCanvasTool(CanvasTool tool, bool eyedropper) {
    canvasTool_ = int(tool);
    eyedropper_ = eyedropper;
    refresh();
}

unsigned BrushPanel::shownParts() const {
    if (eyedropper_) return Colours;
    switch (CanvasTool(canvasTool_)) {
        case CanvasTool::MatteBrush:
        case CanvasTool::MatteEraser:
        case CanvasTool::HoldoutBrush:
        case CanvasTool::HoldoutEraser:
        case CanvasTool::PullDepth:
        case CanvasTool::PushDepth:
        case CanvasTool::SmoothDepth: return Radius;
        case CanvasTool::LengthMap:
        case CanvasTool::DensityMap: return Radius | MapValue;
        case CanvasTool::SmartMatte:
        case CanvasTool::SmartHoldout: return 0;
        case CanvasTool::Select:  // a selected stroke's parameters, else the brush's (below)
        case CanvasTool::None: break;
    }
    if (session_->selectedStrokeData()) return Radius | Smoothing | Hair | Colours;
    switch (session_->tool()) {
        case Tool::Erase: return Radius | Smoothing;
        case Tool::Comb: return Radius | Smoothing | Tilt;
        default: return Radius | Smoothing | Direction | Hair | Tilt | Colours;
    }
}

void BrushPanel::refresh() {
    quiet_ = true;
    const HairParams p = shown();
    const Stroke* st = session_->selectedStrokeData();
    const Tool tool = session_->tool();
    QString title;
    switch (eyedropper_ ? CanvasTool::None : CanvasTool(canvasTool_)) {
        case CanvasTool::MatteBrush: title = tr("Matte brush: where the layer's fur may grow"); break;
        case CanvasTool::MatteEraser: title = tr("Matte eraser: where the layer's fur may not grow"); break;
        case CanvasTool::HoldoutBrush: title = tr("Holdout brush: what lies in front of the fur"); break;
        case CanvasTool::HoldoutEraser: title = tr("Holdout eraser: where the fur shows again"); break;
        case CanvasTool::SmartMatte: title = tr("Smart matte: drag a box around the object"); break;
        case CanvasTool::SmartHoldout: title = tr("Smart holdout: drag a box around what lies in front of the fur"); break;
        case CanvasTool::LengthMap: title = tr("Length map brush: paints toward the map value"); break;
        case CanvasTool::DensityMap: title = tr("Density map brush: paints toward the map value"); break;
        case CanvasTool::PullDepth: title = tr("Pull depth: raises the surface under the brush"); break;
        case CanvasTool::PushDepth: title = tr("Push depth: lowers the surface under the brush"); break;
        case CanvasTool::SmoothDepth: title = tr("Smooth depth: evens out the surface under the brush"); break;
        case CanvasTool::Select:
        case CanvasTool::None: break;
    }
    if (eyedropper_) title = tr("Pick colour: click the photo for the brush's colour");
    if (title.isEmpty())
        title = st                   ? tr("Selected stroke %1: its hairs change as you edit").arg(session_->selectedStroke() + 1)
                : tool == Tool::Comb  ? tr("Comb brush: the next stroke")
                : tool == Tool::Erase ? tr("Erase brush: the next stroke")
                                      : tr("Grow brush: the next stroke");
    box_->setTitle(title);
    const unsigned parts = shownParts();
    for (const auto& [part, w] : parts_) w->setVisible((parts & part) != 0);
    moreBox_->setVisible((parts & Hair) && moreButton_->isChecked());
    for (const Row& row : rows_) row.box->setValue(double(p.*(row.field)));
    radius_->setValue(st ? st->radius : session_->brushRadius());
    smoothing_->setValue(st ? st->smoothing : session_->smoothing());
    const StrokeDirection d = st ? st->direction : session_->strokeDirection();
    direction_->setCurrentIndex(d == StrokeDirection::Photo ? 1 : 0);
    direction_->setEnabled(!st && tool == Tool::Grow);  // a selected stroke shows its own
    mapValue_->setValue(session_->mapValue());
    for (auto [button, c] : {std::pair{rootColour_, p.root_colour}, std::pair{tipColour_, p.tip_colour}}) {
        QPixmap swatch(18, 12);
        swatch.fill(toQColor(c));
        button->setIcon(QIcon(swatch));
    }
    quiet_ = false;
}

void BrushPanel::applyPreset(const BrushPreset& preset) {
    if (const Stroke* st = session_->selectedStrokeData()) {
        session_->editSelectedStroke(preset.params, st->radius, st->smoothing, tr("Stroke preset %1").arg(preset.name));
    } else {
        // The radius stays: it is a tool setting, relative to the photo (the user guide).
        session_->setBrush(preset.params, tr("Brush preset %1").arg(preset.name));
    }
    refresh();
}

void BrushPanel::pickColour(bool tip) {
    HairParams p = shown();
    Rgb& c = tip ? p.tip_colour : p.root_colour;
    const QColor chosen = QColorDialog::getColor(toQColor(c), this, tip ? tr("Tip colour") : tr("Root colour"));
    if (!chosen.isValid()) return;
    c = fromQColor(chosen);
    setShown(p, tip ? tr("tip colour") : tr("root colour"));
    refresh();
}

void BrushPanel::loadPresets() {
    presetList_.clear();
    presets_->clear();
    QStringList files;
    for (const QString& f : QDir(":/presets").entryList({"*.json"}, QDir::Files, QDir::Name)) files << ":/presets/" + f;
    for (const QString& f : QDir(userPresetDir()).entryList({"*.json"}, QDir::Files, QDir::Name)) files << userPresetDir() + "/" + f;
    for (const QString& path : files) {
        QFile f(path);
        if (!f.open(QIODevice::ReadOnly)) continue;
        try {
            presetList_.push_back(parse_preset(f.readAll(), path));
            presets_->addItem(presetList_.back().name);
        } catch (const std::exception&) {
            // A broken preset file of the user's is skipped; the others still load.
        }
    }
}

void BrushPanel::savePreset() {
    bool ok = false;
    const QString name = QInputDialog::getText(this, tr("Save Brush Preset"), tr("Name:"), QLineEdit::Normal, tr("My brush"), &ok);
    if (!ok || name.trimmed().isEmpty()) return;
    BrushPreset p{name.trimmed(), session_->brushRadius(), session_->brush()};
    QDir().mkpath(userPresetDir());
    QString file = name.trimmed();
    file.replace(QRegularExpression("[^A-Za-z0-9_-]+"), "-");
    QFile f(userPresetDir() + "/" + file + ".json");
    if (f.open(QIODevice::WriteOnly | QIODevice::Truncate)) f.write(preset_json(p));
    loadPresets();
    presets_->setCurrentText(p.name);
}

}  // namespace pelt::app
